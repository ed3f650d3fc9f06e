//! The architecture: presets, templates and the configuration they fill in.

use super::*;

/// The architecture presets: every list of presets (the command line's choices, `params`,
/// error messages) reads this one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// A few thousand parameters, for tests and examples.
    Tiny,
    /// The shipped model's architecture.
    Small,
    /// The small architecture on a 17 × 17 template (289 vertices).
    Fine,
    /// The paper's architecture.
    Paper,
}

impl Preset {
    /// Every preset, smallest first.
    pub const ALL: [Preset; 4] = [Preset::Tiny, Preset::Small, Preset::Fine, Preset::Paper];

    /// Its name (as in checkpoints and on the command line).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Tiny => "tiny",
            Preset::Small => "small",
            Preset::Fine => "fine",
            Preset::Paper => "paper",
        }
    }

    /// Its architecture.
    pub fn config(self) -> ModelConfig {
        match self {
            Preset::Tiny => ModelConfig::tiny(),
            Preset::Small => ModelConfig::small(),
            Preset::Fine => ModelConfig::fine(),
            Preset::Paper => ModelConfig::paper(),
        }
    }
}

/// Template of the decoder's query points and of the initial mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Template {
    /// n × n square grid over [-1, 1]².
    Grid,
    /// Odd rows offset by half a column spacing (x spacing 2/(n − ½)): keeps the initial
    /// Delaunay faces away from the square grid's co-circular ties.
    Hex,
}

impl Template {
    /// Every template.
    pub const ALL: [Template; 2] = [Template::Grid, Template::Hex];

    /// Its name (as in checkpoints and on the command line).
    pub fn name(self) -> &'static str {
        match self {
            Template::Grid => "grid",
            Template::Hex => "hex",
        }
    }
}

crate::error::named!(Preset, "preset");
crate::error::named!(Template, "template");

/// The side of the model's view, MNIST's frame.
pub const VIEW_SIDE: usize = 28;

/// The sides the encoder can read the view at ([`ModelConfig::image`]).
pub const ENCODER_SIDES: [usize; 2] = [VIEW_SIDE, 2 * VIEW_SIDE];

/// Architecture and fixed (non-learned) settings of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    /// Preset name.
    pub name: String,
    /// Side of the encoder's view: 28, the model's input as it is, or 56, that input
    /// upsampled bilinearly (four times the patches, each a quarter of the area). The model
    /// reads a `VIEW_SIDE × VIEW_SIDE` image either way.
    pub image: usize,
    /// Patch side (4).
    pub patch: usize,
    /// Model width.
    pub hidden: usize,
    /// Attention heads.
    pub heads: usize,
    /// Encoder blocks.
    pub enc_blocks: usize,
    /// Encoder MLP width.
    pub enc_mlp: usize,
    /// Decoder blocks.
    pub dec_blocks: usize,
    /// Decoder MLP width.
    pub dec_mlp: usize,
    /// Template side (9 → 81 vertices).
    pub grid: usize,
    /// Template kind.
    pub template: Template,
    /// Side w of the decoder's attention window over the template (w × w neighbours per
    /// vertex, in its self-attention and the geometry head's vertex softmax), or `None`:
    /// global attention.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<usize>,
    /// Fourier frequencies (features = 2 × this).
    pub fourier_freqs: usize,
    /// Standard deviation of the Fourier matrix B.
    pub fourier_sigma: f64,
    /// Seed of B.
    pub fourier_seed: u64,
    /// Hidden width of the S-MLP.
    pub surf_hidden: usize,
    /// Scale of the S-MLP output weight at init.
    pub surf_w_scale: f64,
    /// Bias of the S-MLP output at init (s_surf starts near 3× this).
    pub surf_bias: f64,
    /// κ in `atanh(κ·t)`.
    pub vertex_kappa: f64,
    /// The predicted components and holes covering fewer than this many pixel centres of
    /// the view that the model's meshes drop unless told otherwise
    /// ([`PredictedMesh::without_small_features`](crate::PredictedMesh::without_small_features);
    /// `--min-feature` overrides it): part of what a shipped model's mesh is, written by
    /// `meshformer export --min-feature`. 0, every preset's: the faces as predicted.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub min_feature: usize,
    /// Steps of boundary smoothing the model's meshes take after dropping their small
    /// features unless told otherwise
    /// ([`PredictedMesh::with_smoothed_boundary`](crate::PredictedMesh::with_smoothed_boundary);
    /// `--smooth-boundary` overrides it): part of what a shipped model's mesh is, written by
    /// `meshformer export --smooth-boundary`. 0, every preset's: the vertices as predicted.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub smooth_boundary: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl ModelConfig {
    /// The paper's architecture (hidden 256; 4 + 4 blocks, 4 heads; MLP 256 / 512).
    pub fn paper() -> Self {
        ModelConfig {
            name: "paper".into(),
            image: VIEW_SIDE,
            patch: 4,
            hidden: 256,
            heads: 4,
            enc_blocks: 4,
            enc_mlp: 256,
            dec_blocks: 4,
            dec_mlp: 512,
            grid: 9,
            template: Template::Hex,
            window: None,
            fourier_freqs: 128,
            fourier_sigma: 10.0,
            fourier_seed: 0,
            surf_hidden: 16,
            surf_w_scale: 0.1,
            surf_bias: -1.0,
            vertex_kappa: 0.95,
            min_feature: 0,
            smooth_boundary: 0,
        }
    }

    /// The small preset (hidden 64; 2 + 2 blocks, 4 heads; MLP 128).
    pub fn small() -> Self {
        ModelConfig {
            name: "small".into(),
            hidden: 64,
            enc_blocks: 2,
            enc_mlp: 128,
            dec_blocks: 2,
            dec_mlp: 128,
            ..Self::paper()
        }
    }

    /// The fine preset: the small architecture on a 17 × 17 template (289 vertices). No
    /// parameter depends on the template, so a small model's parameters start it.
    pub fn fine() -> Self {
        ModelConfig {
            name: "fine".into(),
            grid: 17,
            ..Self::small()
        }
    }

    /// A tiny model for gradient checks (hidden 8, one block each, 3 × 3 template).
    pub fn tiny() -> Self {
        ModelConfig {
            name: "tiny".into(),
            hidden: 8,
            heads: 2,
            enc_blocks: 1,
            enc_mlp: 8,
            dec_blocks: 1,
            dec_mlp: 8,
            grid: 3,
            fourier_freqs: 4,
            fourier_sigma: 1.0,
            surf_hidden: 4,
            ..Self::paper()
        }
    }

    /// A preset by name (`paper`, `small`, `tiny`).
    pub fn preset(name: &str) -> Option<Self> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .map(Preset::config)
    }

    /// Number of vertices.
    pub fn vertices(&self) -> usize {
        self.grid * self.grid
    }

    /// Template points, row-major (index = grid·row + col), as (x, y).
    pub fn template_points(&self) -> Vec<[f64; 2]> {
        let n = self.grid;
        let step = 2.0 / (n as f64 - 1.0);
        let mut out = Vec::with_capacity(n * n);
        for r in 0..n {
            for k in 0..n {
                let y = -1.0 + r as f64 * step;
                let x = match self.template {
                    Template::Grid => -1.0 + k as f64 * step,
                    Template::Hex => {
                        let sx = 2.0 / (n as f64 - 0.5);
                        -1.0 + sx * (k as f64 + 0.5 * (r % 2) as f64)
                    }
                };
                out.push([x, y]);
            }
        }
        out
    }
}
