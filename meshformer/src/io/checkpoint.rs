//! Checkpoints and model files: safetensors holding the parameters (and, for training
//! checkpoints, the AdamW moments), with the JSON description stored both inside the file's
//! metadata (what loading trusts, so tensors and description can never disagree) and in a
//! `.json` sidecar beside it for people. Every file is written to a temporary file, fsynced
//! and renamed over the old one, so a crash leaves either the old or the new file.

use crate::error::Error;
use crate::io::files::write_atomic;
use crate::model::{Model, ModelConfig};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Key of the JSON description in the safetensors metadata.
const META_KEY: &str = "meshformer";
const FOURIER_KEY: &str = "buffers.fourier_b";

/// What a checkpoint holds besides tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Architecture.
    pub model: ModelConfig,
    /// Training state (absent in a shipped model file).
    pub train: Option<serde_json::Value>,
}

/// A loaded checkpoint.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// Description.
    pub meta: CheckpointMeta,
    /// The model structure (with its stored Fourier matrix).
    pub model: Model,
    /// Parameters in layout order.
    pub params: Vec<f32>,
    /// AdamW first and second moments, if saved.
    pub moments: Option<(Vec<f32>, Vec<f32>)>,
}

fn bytes_of(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The `.json` description written beside a model file: `model.safetensors` →
/// `model.json`; any other name gets `.json` appended (`x.safetensors.bak` →
/// `x.safetensors.bak.json`), so it can never land on an unrelated file's name.
pub fn sidecar(path: &Path) -> PathBuf {
    if path.extension().is_some_and(|e| e == "safetensors") {
        path.with_extension("json")
    } else {
        let mut name = path.as_os_str().to_owned();
        name.push(".json");
        PathBuf::from(name)
    }
}

/// Saves parameters (and optionally AdamW moments) with their description.
pub fn save(
    path: &Path,
    model: &Model,
    params: &[f32],
    moments: Option<(&[f32], &[f32])>,
    train: Option<serde_json::Value>,
) -> Result<(), Error> {
    let meta = CheckpointMeta {
        model: model.config.clone(),
        train,
    };
    let json = serde_json::to_string_pretty(&meta)?;
    let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for s in model.layout().specs() {
        owned.push((
            s.name.clone(),
            s.shape.clone(),
            bytes_of(&params[s.offset..s.offset + s.len()]),
        ));
        if let Some((m, v)) = moments {
            owned.push((
                format!("adam.m.{}", s.name),
                s.shape.clone(),
                bytes_of(&m[s.offset..s.offset + s.len()]),
            ));
            owned.push((
                format!("adam.v.{}", s.name),
                s.shape.clone(),
                bytes_of(&v[s.offset..s.offset + s.len()]),
            ));
        }
    }
    let fb: Vec<u8> = model
        .fourier_b
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    owned.push((FOURIER_KEY.into(), vec![2, model.config.fourier_freqs], fb));
    let views: Vec<(String, TensorView<'_>)> = owned
        .iter()
        .map(|(n, s, b)| {
            let dtype = if n == FOURIER_KEY {
                Dtype::F64
            } else {
                Dtype::F32
            };
            TensorView::new(dtype, s.clone(), b).map(|t| (n.clone(), t))
        })
        .collect::<Result<_, _>>()?;
    let mut md = HashMap::new();
    md.insert(META_KEY.to_string(), json.clone());
    let bytes = safetensors::tensor::serialize(views, Some(md)).map_err(|e| Error::Checkpoint {
        path: path.into(),
        detail: e.to_string(),
    })?;
    write_atomic(path, &bytes)?;
    write_atomic(&sidecar(path), json.as_bytes())
}

/// Loads a checkpoint or model file, checking every tensor against the described layout.
pub fn load(path: &Path) -> Result<Checkpoint, Error> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse(path, &bytes)
}

/// The shipped model's file name, as it stands in the repository's `models/`.
pub const SHIPPED_NAME: &str = "models/meshformer-small.safetensors";

/// The models built into the library (each under 1 MB), so that a program or an installed
/// command meshes without a path: name, file in the repository's `models/`, bytes.
const BUILT_IN: [(&str, &str, &[u8]); 4] = [
    (
        "small",
        SHIPPED_NAME,
        include_bytes!("../../../models/meshformer-small.safetensors"),
    ),
    (
        "fine",
        "models/meshformer-fine.safetensors",
        include_bytes!("../../../models/meshformer-fine.safetensors"),
    ),
    (
        "fine33",
        "models/meshformer-fine33.safetensors",
        include_bytes!("../../../models/meshformer-fine33.safetensors"),
    ),
    (
        "fine33-2h",
        "models/meshformer-fine33-2h.safetensors",
        include_bytes!("../../../models/meshformer-fine33-2h.safetensors"),
    ),
];

/// The names of the built-in models, the default first.
pub const SHIPPED_MODELS: [&str; BUILT_IN.len()] = {
    let mut names = [""; BUILT_IN.len()];
    let mut i = 0;
    while i < names.len() {
        names[i] = BUILT_IN[i].0;
        i += 1;
    }
    names
};

/// The shipped model (the small preset trained on MNIST), built into the library.
pub fn shipped() -> Result<Checkpoint, Error> {
    let (_, file, bytes) = BUILT_IN[0];
    parse(Path::new(file), bytes)
}

/// A built-in model by name (`small`, `fine`, `fine33`, `fine33-2h`), or else the model
/// file at that path (a file named like a built-in model is reached as `./small`).
pub fn named_or_file(spec: &Path) -> Result<Checkpoint, Error> {
    match BUILT_IN.iter().find(|(name, _, _)| spec == Path::new(name)) {
        Some((_, file, bytes)) => parse(Path::new(file), bytes),
        None => load(spec),
    }
}

/// [`load`] on bytes already read; `path` names them in errors.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Checkpoint, Error> {
    let bad = |detail: String| Error::Checkpoint {
        path: path.into(),
        detail,
    };
    let (_, md) = SafeTensors::read_metadata(bytes)
        .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
    let json = md
        .metadata()
        .as_ref()
        .and_then(|m| m.get(META_KEY))
        .ok_or_else(|| bad("no meshformer description in the metadata".into()))?;
    let meta: CheckpointMeta =
        serde_json::from_str(json).map_err(|e| bad(format!("bad description: {e}")))?;
    validate_config(&meta.model).map_err(&bad)?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
    // One checked read for every tensor: present, of the expected dtype and shape, finite.
    let read = |name: &str, dtype: Dtype, shape: &[usize]| -> Result<Vec<f64>, Error> {
        let t = st
            .tensor(name)
            .map_err(|_| bad(format!("missing tensor {name}")))?;
        if t.dtype() != dtype || t.shape() != shape {
            return Err(bad(format!(
                "tensor {name} is {:?} {:?}, expected {dtype:?} {shape:?}",
                t.dtype(),
                t.shape()
            )));
        }
        let v: Vec<f64> = match dtype {
            Dtype::F64 => t
                .data()
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8-byte chunk")))
                .collect(),
            _ => t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().expect("4-byte chunk")) as f64)
                .collect(),
        };
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("tensor {name} has a non-finite value at {i}")));
        }
        Ok(v)
    };
    let read_f32 = |name: &str, shape: &[usize]| -> Result<Vec<f32>, Error> {
        Ok(read(name, Dtype::F32, shape)?
            .into_iter()
            .map(|x| x as f32)
            .collect())
    };
    let fb = read(FOURIER_KEY, Dtype::F64, &[2, meta.model.fourier_freqs])?;
    let model = Model::with_fourier(meta.model.clone(), fb);
    let n = model.parameter_count();
    let mut params = vec![0f32; n];
    let has_moments = st
        .tensor(&format!("adam.m.{}", model.layout().specs()[0].name))
        .is_ok();
    let (mut m, mut v) = if has_moments {
        (vec![0f32; n], vec![0f32; n])
    } else {
        (Vec::new(), Vec::new())
    };
    for s in model.layout().specs() {
        params[s.offset..s.offset + s.len()].copy_from_slice(&read_f32(&s.name, &s.shape)?);
        if has_moments {
            m[s.offset..s.offset + s.len()]
                .copy_from_slice(&read_f32(&format!("adam.m.{}", s.name), &s.shape)?);
            v[s.offset..s.offset + s.len()]
                .copy_from_slice(&read_f32(&format!("adam.v.{}", s.name), &s.shape)?);
        }
    }
    Ok(Checkpoint {
        meta,
        model,
        params,
        moments: has_moments.then_some((m, v)),
    })
}

/// Rejects architectures that cannot be built (so a corrupt description is an error, not a
/// panic or a huge allocation).
pub fn validate_config(c: &ModelConfig) -> Result<(), String> {
    let sides = crate::model::ENCODER_SIDES;
    let window_ok = c
        .window
        .is_none_or(|w| w % 2 == 1 && (3..=c.grid).contains(&w));
    // (field, holds, what it must be): the first that fails names the error.
    let checks = [
        (
            "image",
            sides.contains(&c.image),
            format!("one of the encoder's sides {sides:?}"),
        ),
        (
            "patch",
            c.patch > 0 && c.image.is_multiple_of(c.patch),
            "a divisor of the encoder's side".into(),
        ),
        ("hidden", (1..=4096).contains(&c.hidden), "1 to 4096".into()),
        ("heads", (1..=64).contains(&c.heads), "1 to 64".into()),
        (
            "hidden",
            c.hidden.is_multiple_of(c.heads.max(1)),
            "a multiple of heads".into(),
        ),
        ("enc_blocks", c.enc_blocks <= 64, "at most 64".into()),
        ("dec_blocks", c.dec_blocks <= 64, "at most 64".into()),
        (
            "enc_mlp",
            (1..=16384).contains(&c.enc_mlp),
            "1 to 16384".into(),
        ),
        (
            "dec_mlp",
            (1..=16384).contains(&c.dec_mlp),
            "1 to 16384".into(),
        ),
        (
            "grid",
            (2..=64).contains(&c.grid),
            "a template side of 2 to 64".into(),
        ),
        (
            "window",
            window_ok,
            "an odd window side from 3 to the template side".into(),
        ),
        (
            "fourier_freqs",
            (1..=16384).contains(&c.fourier_freqs),
            "1 to 16384".into(),
        ),
        (
            "surf_hidden",
            (1..=4096).contains(&c.surf_hidden),
            "1 to 4096".into(),
        ),
        (
            "vertex_kappa",
            c.vertex_kappa > 0.0 && c.vertex_kappa < 1.0,
            "in (0, 1)".into(),
        ),
        (
            "fourier_sigma",
            c.fourier_sigma.is_finite(),
            "finite".into(),
        ),
        ("surf_bias", c.surf_bias.is_finite(), "finite".into()),
        ("surf_w_scale", c.surf_w_scale.is_finite(), "finite".into()),
    ];
    match checks.into_iter().find(|(_, ok, _)| !ok) {
        None => Ok(()),
        Some((field, _, want)) => Err(format!(
            "unsupported architecture: {field} must be {want}, not {}",
            field_value(c, field)
        )),
    }
}

/// A field of the architecture as the checkpoint's JSON writes it.
fn field_value(c: &ModelConfig, field: &str) -> String {
    serde_json::to_value(c)
        .ok()
        .and_then(|v| v.get(field).map(|x| x.to_string()))
        .unwrap_or_else(|| "nothing".into())
}
