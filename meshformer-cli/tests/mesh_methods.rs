//! The three methods at the images' own resolution: the refined method never gives up
//! coverage or topology, exported files round-trip to the same metrics, and `mesh` never
//! loses a file or meshes a blank image.

mod common;
use common::{fails_with, meshformer};

use mesh_metrics::{binary_image_topology, mesh_topology};
use meshformer::NativeImage;
use meshformer::PredictedMesh;
use meshformer::evaluate_mesh;
use meshformer::export::{Format, to_json};
use meshformer::{MeshSettings, Method, mesh_native};
use meshformer::{RefinedConfig, refine_mesh};
use proptest::prelude::*;
use std::path::Path;

/// A random blob image: a few discs and rings, anti-aliased.
fn blobs(w: usize, h: usize, seed: u64) -> NativeImage {
    let mut s = seed | 1;
    let mut rnd = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut px = vec![0f32; w * h];
    for _ in 0..1 + (rnd() * 4.0) as usize {
        let (cx, cy) = (rnd() * w as f64, rnd() * h as f64);
        let r = 1.0 + rnd() * w.min(h) as f64 / 4.0;
        let ring = rnd() < 0.4;
        for y in 0..h {
            for x in 0..w {
                let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
                let v = if ring {
                    (1.5 - (d - r).abs()).clamp(0.0, 1.0)
                } else {
                    (r - d + 0.5).clamp(0.0, 1.0)
                };
                px[y * w + x] = px[y * w + x].max(v as f32);
            }
        }
    }
    NativeImage {
        width: w,
        height: h,
        pixels: px,
    }
}

fn wrong_and_folds(
    v: &[[f64; 2]],
    f: &[[u32; 3]],
    mask: &[bool],
    w: usize,
    h: usize,
) -> (usize, usize) {
    let ndc: Vec<[f64; 2]> = v
        .iter()
        .map(|p| [-1.0 + 2.0 * p[0] / w as f64, -1.0 + 2.0 * p[1] / h as f64])
        .collect();
    let c = soft_raster::hard_coverage(&ndc, f, None, w, h).unwrap();
    (
        c.iter().zip(mask).filter(|(c, m)| (**c > 0) != **m).count(),
        c.iter().filter(|&&c| c > 1).count(),
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Tolerance: none. The refined mesh puts no more centres on the wrong side than its
    /// start, covers none twice, keeps the start's components and holes, stays manifold
    /// and positively oriented, and its quality term does not rise.
    #[test]
    fn refined_meshes_never_lose_coverage_or_topology(
        w in 8usize..40, h in 8usize..40, seed in any::<u64>(), budget in 12usize..100,
    ) {
        let img = blobs(w, h, seed);
        let px: Vec<f64> = img.pixels.iter().map(|&v| v as f64).collect();
        let opts = contour_mesh::MeshOptions::DEFAULT.with_max_vertices(budget).with_angle_limit(30.0).with_drop_smallest(true);
        let start = contour_mesh::mesh_image(&px, w, h, &opts).unwrap();
        let mask = mesh_metrics::threshold(&img.pixels, 0.5);
        let cfg = RefinedConfig::DEFAULT.with_sweeps(8);
        let (v, f, stats) = refine_mesh(&start.vertices, &start.faces, &mask, w, h, &cfg).unwrap();
        let (w0, f0) = wrong_and_folds(&start.vertices, &start.faces, &mask, w, h);
        let (w1, f1) = wrong_and_folds(&v, &f, &mask, w, h);
        prop_assert_eq!(stats.start_mismatch, w0);
        prop_assert!(w1 <= w0, "{} centres wrong, start {}", w1, w0);
        prop_assert!(f1 <= f0);
        prop_assert!(stats.quality_end <= stats.quality_start + 1e-12);
        let (t0, t1) = (mesh_topology(v.len(), &start.faces).unwrap(), mesh_topology(v.len(), &f).unwrap());
        prop_assert_eq!((t0.components, t0.holes), (t1.components, t1.holes));
        prop_assert_eq!(t1.non_manifold_edges + t1.non_manifold_vertices, 0);
        for t in &f {
            let [a, b, c] = t.map(|i| v[i as usize]);
            prop_assert!((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0.0);
        }
        if w0 == 0 {
            let it = binary_image_topology(&mask, w, h).unwrap();
            prop_assert_eq!((t1.components, t1.holes), (it.components, it.holes));
        }
    }

    /// JSON written at the image's own resolution, read back and hard-rasterized, gives the
    /// same metrics; its pixel-frame vertices are its NDC vertices mapped onto the image.
    #[test]
    fn native_json_round_trips_to_the_same_metrics(
        w in 6usize..48, h in 6usize..48, seed in any::<u64>(), refined in any::<bool>(),
    ) {
        let img = blobs(w, h, seed);
        let mut s = MeshSettings::new(if refined { Method::Refined } else { Method::Classical });
        s.refined = s.refined.with_sweeps(4);
        let mesh = mesh_native(&img, None, &s).unwrap();
        let json: serde_json::Value = serde_json::from_str(&to_json(&mesh, w, h)).unwrap();
        prop_assert_eq!(json["width"].as_u64(), Some(w as u64));
        prop_assert_eq!(json["height"].as_u64(), Some(h as u64));
        let read = |k: &str| -> Vec<[f64; 2]> {
            serde_json::from_value(json[k].clone()).unwrap()
        };
        let (ndc, px) = (read("vertices"), read("vertices_px"));
        for (a, b) in ndc.iter().zip(&px) {
            prop_assert!((b[0] - (a[0] + 1.0) * w as f64 / 2.0).abs() < 1e-9);
            prop_assert!((b[1] - (a[1] + 1.0) * h as f64 / 2.0).abs() < 1e-9);
        }
        let faces: Vec<[u32; 3]> = serde_json::from_value(json["faces"].clone()).unwrap();
        let back = PredictedMesh::from_faces(ndc, faces);
        let (mut s0, mut s1) = (Vec::new(), Vec::new());
        let e0 = evaluate_mesh(&mesh, &img.pixels, w, h, &mut s0).unwrap();
        let e1 = evaluate_mesh(&back, &img.pixels, w, h, &mut s1).unwrap();
        prop_assert_eq!(e0, e1);
        prop_assert_eq!(s0, s1);
    }
}

#[test]
fn the_model_view_maps_back_onto_the_image() {
    // A 60 × 40 image with a bar of ink: the view transform and its inverse agree, and the
    // crop's corner lands where the transform says.
    let (w, h) = (60, 40);
    let mut px = vec![0f32; w * h];
    for y in 10..30 {
        for x in 20..26 {
            px[y * w + x] = 1.0;
        }
    }
    let img = NativeImage {
        width: w,
        height: h,
        pixels: px,
    };
    let (view, t) = img.view();
    assert_eq!(view.len(), 28 * 28);
    assert_eq!(t.origin, [20.0, 10.0]);
    let p = [23.7, 17.2];
    let v = [0, 1].map(|a| (p[a] - t.origin[a]) * t.scale[a] + t.offset[a]);
    let q = t.to_native(v);
    assert!((q[0] - p[0]).abs() < 1e-12 && (q[1] - p[1]).abs() < 1e-12);
    // The bar is 20 high, so the view's long side is 20 pixels: 1 view pixel per native.
    assert_eq!(t.scale, [1.0, 1.0]);
}

#[test]
fn every_format_states_its_frame() {
    let img = blobs(30, 20, 7);
    let mesh = mesh_native(&img, None, &MeshSettings::new(Method::Classical)).unwrap();
    let obj =
        String::from_utf8(Format::Obj.encode(&mesh, &img.pixels, 30, 20, 2).unwrap()).unwrap();
    assert!(obj.starts_with("# meshformer mesh of a 30x20 image\n# frame: x right, y up"));
    assert!(obj.contains("vn 0 0 1"));
    // y up: every face is counter-clockwise in the file's own frame.
    let v: Vec<[f64; 2]> = obj
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let x: Vec<f64> = l.split(' ').map(|t| t.parse().unwrap()).collect();
            [x[0], x[1]]
        })
        .collect();
    let mut faces = 0;
    for l in obj.lines().filter_map(|l| l.strip_prefix("f ")) {
        let i: Vec<usize> = l
            .split(' ')
            .map(|t| t.split('/').next().unwrap().parse::<usize>().unwrap() - 1)
            .collect();
        let (a, b, c) = (v[i[0]], v[i[1]], v[i[2]]);
        assert!((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0.0);
        faces += 1;
    }
    assert_eq!(faces, mesh.faces.len());
    let svg =
        String::from_utf8(Format::Svg.encode(&mesh, &img.pixels, 30, 20, 2).unwrap()).unwrap();
    assert!(svg.contains("viewBox=\"0 0 30 20\"") && svg.contains("pixel frame"));
    let png = Format::Png.encode(&mesh, &img.pixels, 30, 20, 2).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

fn png(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Vec<u8> {
    let mut img = image::RgbaImage::new(w, h);
    for (x, y, p) in img.enumerate_pixels_mut() {
        *p = image::Rgba(f(x, y));
    }
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgba8(img)
        .write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )
        .unwrap();
    bytes
}

#[test]
fn mesh_never_overwrites_never_collides_and_warns_on_blank_images() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    // Black ink on a transparent background, 50 × 30: a ring.
    let ring = png(50, 30, |x, y| {
        let d = ((x as f64 - 25.0).powi(2) + (y as f64 - 15.0).powi(2)).sqrt();
        if (8.0..12.0).contains(&d) {
            [0, 0, 0, 255]
        } else {
            [0, 0, 0, 0]
        }
    });
    std::fs::write(p("ring.png"), &ring).unwrap();
    std::fs::create_dir_all(p("x")).unwrap();
    std::fs::write(p("x/ring.png"), &ring).unwrap();
    std::fs::write(p("blank.png"), png(20, 20, |_, _| [255, 255, 255, 255])).unwrap();
    let out_dir = p("out");
    let run = |extra: &[&str]| {
        let mut a = vec![
            "mesh",
            "--method",
            "Classical",
            "--format",
            "JSON,obj",
            "--out",
            &out_dir,
        ];
        a.extend_from_slice(extra);
        meshformer(&a)
    };

    let o = run(&[&p("ring.png"), &p("blank.png")]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("blank.png: no pixel reaches the ink threshold"),
        "{stderr}"
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("wrote 2 meshes"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("out/ring.json")).unwrap()).unwrap();
    assert_eq!(
        (json["width"].as_u64(), json["height"].as_u64()),
        (Some(50), Some(30))
    );
    let faces = json["faces"].as_array().unwrap().len();
    assert!(faces > 0, "the transparent picture's ink was lost");
    let t = mesh_topology(
        json["vertices"].as_array().unwrap().len(),
        &serde_json::from_value::<Vec<[u32; 3]>>(json["faces"].clone()).unwrap(),
    )
    .unwrap();
    assert_eq!((t.components, t.holes), (1, 1));
    let blank: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p("out/blank.json")).unwrap()).unwrap();
    assert!(blank["faces"].as_array().unwrap().is_empty());

    // A second run into the same directory refuses and leaves the files as they were.
    let before = std::fs::read(p("out/ring.json")).unwrap();
    let o = run(&[&p("ring.png")]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists; pass --force"));
    assert_eq!(std::fs::read(p("out/ring.json")).unwrap(), before);
    assert!(run(&[&p("ring.png"), "--force"]).status.success());

    // Two inputs that would write the same names: refused before anything is written.
    let fresh = p("fresh");
    let o = meshformer(&[
        "mesh",
        "--method",
        "classical",
        "--out",
        &fresh,
        &p("ring.png"),
        &p("x/ring.png"),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("would both write ring.*"));
    assert!(!Path::new(&fresh).exists());
}

/// 36 dots (6 × 6, 4 × 4 pixels each) on a 128 × 128 page: more contours than 81 vertices
/// hold.
#[test]
fn a_budget_that_binds_is_never_met_silently() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    let dots = png(128, 128, |x, y| {
        let on = |v: u32| (8..8 + 6 * 20).contains(&v) && (v - 8) % 20 < 4;
        if on(x) && on(y) {
            [0, 0, 0, 255]
        } else {
            [255, 255, 255, 255]
        }
    });
    std::fs::write(p("dots.png"), &dots).unwrap();
    let (out, input) = (p("out"), p("dots.png"));
    let run = |extra: &[&str]| classical_json(&input, &out, extra);
    for method in ["classical", "refined"] {
        let o = meshformer(&[
            "mesh", "--method", method, "--format", "json", "--out", &out, &input,
        ]);
        fails_with(&o, "36 contours need about");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("dots.png: ") && err.contains("ink of 16 pixels at columns "),
            "{err}"
        );
        assert!(
            err.contains("hint: --max-vertices ") && err.contains("--drop-smallest"),
            "{err}"
        );
        assert!(
            !Path::new(&out).join("dots.json").exists(),
            "{method} wrote a mesh"
        );
    }
    // Asked to drop: each dropped dot named, the rest meshed.
    let o = run(&["--drop-smallest"]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let named = err
        .matches("the vertex budget dropped ink of 16 pixels")
        .count();
    assert!(named > 0 && named < 36, "{err}");
    // No budget: every dot kept, nothing dropped.
    let o = run(&["--max-vertices", "none"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("dropped"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(Path::new(&out).join("dots.json")).unwrap())
            .unwrap();
    let faces = json["faces"].as_array().unwrap().len();
    assert!(faces >= 36 * 2, "{faces}");
    // A budget below a triangle, or a word that is not `none`, names the flag.
    fails_with(
        &run(&["--max-vertices", "2"]),
        "'--max-vertices <MAX_VERTICES>'",
    );
    fails_with(
        &run(&["--max-vertices", "many"]),
        "neither a whole number nor `none`",
    );
}

/// `meshformer mesh --method classical --format json --force --out OUT EXTRA… INPUT`.
fn classical_json(input: &str, out: &str, extra: &[&str]) -> std::process::Output {
    let mut a = vec![
        "mesh",
        "--method",
        "classical",
        "--format",
        "json",
        "--force",
        "--out",
        out,
    ];
    a.extend(extra);
    a.push(input);
    meshformer(&a)
}

/// The topology (components, holes) and the area in square pixels of the mesh `mesh`
/// wrote as JSON.
fn json_topology(path: &Path) -> ((usize, i64), f64) {
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let faces: Vec<[u32; 3]> = serde_json::from_value(j["faces"].clone()).unwrap();
    let v: Vec<[f64; 2]> = serde_json::from_value(j["vertices_px"].clone()).unwrap();
    let t = mesh_topology(v.len(), &faces).unwrap();
    let area: f64 = faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| v[i as usize]);
            ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs() / 2.0
        })
        .sum();
    ((t.components, t.holes), area)
}

/// A dark ring photographed on paper whose lighting falls from 0.95 to 0.45 across the
/// frame, with three one-pixel specks of dust.
#[test]
fn pictures_as_they_come_uneven_light_and_specks() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    let photo = png(96, 72, |x, y| {
        let light = 0.95 - 0.5 * x as f64 / 95.0;
        let d = ((x as f64 + 0.5 - 48.0).powi(2) + (y as f64 + 0.5 - 36.0).powi(2)).sqrt();
        let speck = [(6, 6), (88, 10), (10, 64)].contains(&(x, y));
        let g = if (16.0..24.0).contains(&d) || speck {
            0.3 * light
        } else {
            light
        };
        let v = (255.0 * g).round() as u8;
        [v, v, v, 255]
    });
    std::fs::write(p("ring.png"), &photo).unwrap();
    let (out, input) = (p("out"), p("ring.png"));
    let mesh = |extra: &[&str]| {
        let mut a = vec!["--max-vertices", "none"];
        a.extend(extra);
        let o = classical_json(&input, &out, &a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (
            json_topology(&Path::new(&out).join("ring.json")),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    // The fixed level takes the darkest paper as ink: 10 columns of it beside the ring.
    let ((_, fixed_area), _) = (mesh(&[]).0, ());
    // The local threshold finds the ring and the specks; the minimum area drops the specks
    // and names each.
    let ((local, local_area), _) = mesh(&["--threshold", "local"]);
    assert_eq!(local, (4, 1));
    assert!(
        fixed_area > local_area + 500.0,
        "{fixed_area} vs {local_area}"
    );
    let ring = std::f64::consts::PI * (24.0f64.powi(2) - 16.0f64.powi(2));
    assert!(
        (local_area - ring).abs() < 0.05 * ring,
        "{local_area} vs {ring}"
    );
    let ((clean, _), err) = mesh(&["--threshold", "local", "--min-component-area", "4"]);
    assert_eq!(clean, (1, 1));
    assert_eq!(
        err.matches("dropped a speck under --min-component-area: ink of 1 pixel at ")
            .count(),
        3,
        "{err}"
    );
    assert!(err.contains("column 88, row 10"), "{err}");
    // Bad values name the flag.
    for (flag, value) in [
        ("--threshold", "dark"),
        ("--local-window", "4"),
        ("--local-offset", "-1"),
    ] {
        let bad = p("bad");
        let mut a = vec!["mesh", "--threshold", "local", flag, value, "--out", &bad];
        let input = p("ring.png");
        a.push(&input);
        let o = meshformer(&a);
        assert!(!o.status.success() && !String::from_utf8_lossy(&o.stderr).contains("panicked"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(flag), "{flag}: {err}");
        assert!(!Path::new(&bad).exists(), "{flag} wrote output");
    }
}

/// Triangle-class controls: with no budget, a minimum angle and a maximum area hold for
/// every triangle; values past what they can promise are refused by name.
#[test]
fn minimum_angle_and_maximum_area_hold_without_a_budget() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    // A dark bar on white paper, 60 × 40, the bar 44 × 20.
    let bar = png(60, 40, |x, y| {
        if (8..52).contains(&x) && (10..30).contains(&y) {
            [0, 0, 0, 255]
        } else {
            [255, 255, 255, 255]
        }
    });
    std::fs::write(p("bar.png"), &bar).unwrap();
    let (out, input) = (p("out"), p("bar.png"));
    let o = classical_json(
        &input,
        &out,
        &[
            "--max-vertices",
            "none",
            "--min-angle",
            "30",
            "--max-area",
            "8",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(Path::new(&out).join("bar.json")).unwrap())
            .unwrap();
    let faces: Vec<[u32; 3]> = serde_json::from_value(j["faces"].clone()).unwrap();
    let v: Vec<[f64; 2]> = serde_json::from_value(j["vertices_px"].clone()).unwrap();
    let mut area = 0.0;
    for f in &faces {
        let [a, b, c] = f.map(|i| v[i as usize]);
        let twice = ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs();
        assert!(twice / 2.0 <= 8.0 + 1e-9, "{f:?}: area {}", twice / 2.0);
        area += twice / 2.0;
        for (p, q, r) in [(a, b, c), (b, c, a), (c, a, b)] {
            let (u, w) = ([q[0] - p[0], q[1] - p[1]], [r[0] - p[0], r[1] - p[1]]);
            let cos = (u[0] * w[0] + u[1] * w[1]) / (u[0].hypot(u[1]) * w[0].hypot(w[1]));
            assert!(
                cos.acos().to_degrees() >= 30.0 - 1e-6,
                "{f:?}: {}°",
                cos.acos().to_degrees()
            );
        }
    }
    // The bar's 880 pixels, less the corners the pixel-exact contour cuts off.
    assert!(area > 860.0 && area <= 880.0 + 1e-9, "{area}");
    for (flag, value, says) in [
        ("--min-angle", "40", "0 to 34 degrees"),
        ("--max-area", "0.5", "at least 1 square pixel"),
        ("--max-area", "-3", "--max-area"),
    ] {
        let o = classical_json(&input, &p("bad"), &[flag, value]);
        fails_with(&o, says);
        assert!(!Path::new(&p("bad")).exists());
    }
}

/// A label image through `mesh --regions`: every grey level a region whose faces cover
/// exactly its pixels' centres, shared boundaries, and the refusals of what does not apply.
#[test]
fn label_images_mesh_into_tagged_regions() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    // Four grey levels: paper, a square, a ring in it touching a second square at a corner.
    let level = |x: u32, y: u32| -> u8 {
        let (cx, cy) = (x as f64 - 19.5, y as f64 - 15.5);
        let r = cx.hypot(cy);
        if (8.0..12.0).contains(&r) {
            40
        } else if (5..35).contains(&x) && (3..28).contains(&y) {
            120
        } else if (35..44).contains(&x) && (28..32).contains(&y) {
            200
        } else {
            255
        }
    };
    std::fs::write(
        p("labels.png"),
        png(48, 32, |x, y| {
            let g = level(x, y);
            [g, g, g, 255]
        }),
    )
    .unwrap();
    let out = classical_json(
        &p("labels.png"),
        &p("out"),
        &["--regions", "--max-vertices", "none"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("4 regions"));
    // Every pixel centre lies only in faces of its own grey level's region.
    let check_regions = |path: &str| {
        let j = read_json(path);
        let values: Vec<f64> = serde_json::from_value(j["region_values"].clone()).unwrap();
        assert_eq!(values.len(), 4);
        // Region k is the k-th smallest value: the ink-bright image (dark levels high).
        let grey_of_region = |k: u32| 255.0 * (1.0 - values[k as usize - 1]);
        centres_in_own_region(&j, 48, 32, &|r, x, y| {
            (grey_of_region(r) - level(x, y) as f64).abs() < 0.6
        });
    };
    check_regions(&p("out/labels.json"));
    // `mesh --regions` with the method and other arguments, then the input.
    let regions = |method: &str, extra: &[&str]| {
        let mut a = vec!["mesh", "--regions", "--method", method];
        a.extend(extra);
        let input = p("labels.png");
        a.push(&input);
        meshformer(&a)
    };
    fails_with(
        &regions("model", &["--out", &p("m")]),
        "regions are meshed by the classical and refined methods, not by model",
    );
    // refined keeps every centre in its region too, with better triangles.
    let out = regions(
        "refined",
        &[
            "--max-vertices",
            "none",
            "--format",
            "json",
            "--out",
            &p("r"),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let shapes = |path: &str| -> Vec<f64> {
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let faces: Vec<[u32; 3]> = serde_json::from_value(j["faces"].clone()).unwrap();
        let v: Vec<[f64; 2]> = serde_json::from_value(j["vertices_px"].clone()).unwrap();
        let mut q: Vec<f64> = faces
            .iter()
            .map(|f| mesh_metrics::knupp_shape(f.map(|i| v[i as usize])))
            .collect();
        q.sort_by(f64::total_cmp);
        q
    };
    check_regions(&p("r/labels.json"));
    let (c, r) = (shapes(&p("out/labels.json")), shapes(&p("r/labels.json")));
    assert!(
        r[r.len() / 20] > c[c.len() / 20],
        "5th percentile {} vs {}",
        r[r.len() / 20],
        c[c.len() / 20]
    );
    fails_with(
        &regions("classical", &["--threshold", "otsu"]),
        "cannot be used with",
    );
    fails_with(
        &regions("classical", &["--max-vertices", "10", "--out", &p("b")]),
        "regions need",
    );
}

fn read_json(path: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every pixel centre of a `w × h` label mesh (its JSON) lies in some face, and `own(region,
/// x, y)` holds for the region of every face that holds it.
fn centres_in_own_region(
    j: &serde_json::Value,
    w: u32,
    h: u32,
    own: &dyn Fn(u32, u32, u32) -> bool,
) {
    let faces: Vec<[u32; 3]> = serde_json::from_value(j["faces"].clone()).unwrap();
    let v: Vec<[f64; 2]> = serde_json::from_value(j["vertices_px"].clone()).unwrap();
    let regions: Vec<u32> = serde_json::from_value(j["regions"].clone()).unwrap();
    assert_eq!(regions.len(), faces.len());
    for y in 0..h {
        for x in 0..w {
            let c = [x as f64 + 0.5, y as f64 + 0.5];
            let holding: Vec<u32> = faces
                .iter()
                .zip(&regions)
                .filter(|(f, _)| {
                    let [a, b, d] = f.map(|i| v[i as usize]);
                    let o = |p: [f64; 2], q: [f64; 2]| {
                        (q[0] - p[0]) * (c[1] - p[1]) - (q[1] - p[1]) * (c[0] - p[0])
                    };
                    o(a, b) >= 0.0 && o(b, d) >= 0.0 && o(d, a) >= 0.0
                })
                .map(|(_, &r)| r)
                .collect();
            assert!(!holding.is_empty(), "centre {c:?} in no face");
            for r in holding {
                assert!(own(r, x, y), "centre {c:?} in a face of region {r}");
            }
        }
    }
}

/// A colour label image: two colours of exactly the same luma (one grey level, one region
/// were the picture read as grey) are two regions, each with its colour in the JSON, and
/// both mesher methods keep every pixel centre in its own colour's faces.
#[test]
fn colour_label_images_keep_colours_of_one_grey_level_apart() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    let (red, green, paper) = ([212, 0, 0, 255], [0, 61, 20, 255], [255, 255, 255, 255]);
    let colour = |x: u32, y: u32| -> [u8; 4] {
        match (x, y) {
            (5..20, 5..25) => red,
            (20..35, 8..22) => green,
            _ => paper,
        }
    };
    std::fs::write(p("colours.png"), png(40, 30, colour)).unwrap();
    for method in ["classical", "refined"] {
        let out = meshformer(&[
            "mesh",
            "--regions",
            "--method",
            method,
            "--max-vertices",
            "none",
            "--format",
            "json",
            "--out",
            &p(method),
            &p("colours.png"),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).contains("3 regions"));
        let j = read_json(&p(&format!("{method}/colours.json")));
        let colours: Vec<[u8; 4]> = serde_json::from_value(j["region_colours"].clone()).unwrap();
        let values: Vec<f64> = serde_json::from_value(j["region_values"].clone()).unwrap();
        assert_eq!(colours.len(), 3);
        for c in [red, green, paper] {
            assert!(colours.contains(&c), "{colours:?}");
        }
        let at = |c: [u8; 4]| colours.iter().position(|&k| k == c).unwrap();
        assert_eq!(values[at(red)], values[at(green)], "{values:?}");
        centres_in_own_region(&j, 40, 30, &|r, x, y| {
            colours[r as usize - 1] == colour(x, y)
        });
    }
}
