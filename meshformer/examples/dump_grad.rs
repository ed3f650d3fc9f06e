// Dev tool: loss and gradient of one batch for a checkpoint, for comparison with the peer.
use meshformer::data::{Split, load_mnist};
use meshformer::pipeline::{LossConfig, Workspace, sample_step, target_of};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let ck = meshformer::checkpoint::load(std::path::Path::new(&args[1])).unwrap();
    let (imgs, _) = load_mnist(std::path::Path::new("data/mnist"), Split::Train).unwrap();
    let n: usize = args[2].parse().unwrap();
    let cfg = LossConfig { epsilon: 0.0, ..Default::default() };
    let mut ws = Workspace::new(&cfg).unwrap();
    let params: Vec<f64> = ck.params.iter().map(|&x| x as f64).collect();
    let mut grads = vec![0.0f64; params.len()];
    let mut loss = 0.0;
    for i in 0..n {
        let img = imgs.image(i);
        let t = target_of(img, 28, 56).unwrap();
        let s = sample_step(&ck.model, &params, &mut grads, img, &t, -1.0 / n as f64, &cfg, &mut ws).unwrap();
        loss += (1.0 - s.iou) / n as f64;
    }
    println!("loss {loss}");
    let g: Vec<f32> = grads.iter().map(|&x| x as f32).collect();
    meshformer::checkpoint::save(std::path::Path::new(&args[3]), &ck.model, &g, None, None).unwrap();
}
