//! The crate's typed error.

use std::path::PathBuf;

/// Everything that can go wrong in meshformer, each saying what and where.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// An IDX file ended before its header said it would.
    #[error("{path}: truncated IDX file: header promises {expected} bytes, file has {got}")]
    IdxTruncated {
        /// The file.
        path: PathBuf,
        /// Bytes the header implies.
        expected: u64,
        /// Bytes present.
        got: u64,
    },
    /// An IDX file has bytes after its data.
    #[error("{path}: IDX file has trailing data after the {expected} bytes its header describes")]
    IdxTrailingData {
        /// The file.
        path: PathBuf,
        /// Bytes the header implies.
        expected: u64,
    },
    /// Not an IDX file of the expected kind.
    #[error("{path}: bad IDX magic {found:#010x}, expected {expected} ({kind})")]
    IdxBadMagic {
        /// The file.
        path: PathBuf,
        /// Magic number found.
        found: u32,
        /// Magic expected.
        expected: u32,
        /// "images" or "labels".
        kind: &'static str,
    },
    /// Dimensions that make no sense (zero-sized images, say).
    #[error("{path}: bad IDX dimensions: {detail}")]
    IdxDimensions {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
    /// A header that claims more data than is plausible; refused before allocating.
    #[error("{path}: IDX header claims {claimed} bytes of data, over the {limit}-byte limit")]
    IdxOversizedHeader {
        /// The file.
        path: PathBuf,
        /// Bytes claimed.
        claimed: u128,
        /// The limit.
        limit: u64,
    },
    /// Images and labels disagree in count.
    #[error("{images_path}: {images} images, but {labels_path}: {labels} labels")]
    CountMismatch {
        /// Images file.
        images_path: PathBuf,
        /// Image count.
        images: usize,
        /// Labels file.
        labels_path: PathBuf,
        /// Label count.
        labels: usize,
    },
    /// An image file could not be decoded.
    #[error("{path}: cannot read image: {detail}")]
    Image {
        /// The file.
        path: PathBuf,
        /// Decoder message.
        detail: String,
    },
    /// A checkpoint or model file is missing pieces or corrupt.
    #[error("{path}: bad checkpoint: {detail}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
    /// Meshing one input of several failed.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The input.
        path: PathBuf,
        /// What failed.
        source: Box<Error>,
    },
    /// Two inputs would write the same output files.
    #[error("{} and {} would both write {name}.*: rename one or mesh them into different --out directories", first.display(), second.display())]
    SameOutput {
        /// The first input.
        first: PathBuf,
        /// The second.
        second: PathBuf,
        /// The output name they share.
        name: String,
    },
    /// A name (of a preset, template, method, format) that names none.
    #[error("unknown {what} {got:?}; expected one of: {expected}")]
    UnknownName {
        /// What was named ("preset").
        what: &'static str,
        /// The name given.
        got: String,
        /// The names there are.
        expected: String,
    },
    /// An architecture that cannot be built, naming the field.
    #[error("{0}")]
    Architecture(String),
    /// A setting outside its range.
    #[error("{what} is {got}, expected {expected}")]
    InvalidValue {
        /// The setting ("hole_weight").
        what: &'static str,
        /// Its value.
        got: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// Something that must hold at least one item holds none (a batch, a training set) or
    /// a count that must be at least 1 is 0.
    #[error("empty {0}: at least one is needed")]
    Empty(&'static str),
    /// The `model` method without a model.
    #[error("the model method needs a model")]
    NoModel,
    /// Regions asked of a method that meshes one silhouette.
    #[error("regions are meshed by the classical and refined methods, not by {method}")]
    RegionsMethod {
        /// The method asked.
        method: &'static str,
    },
    /// More regions than the refined mesher's step test can track over the image.
    #[error(
        "refining {regions} regions of a {width}x{height} image tracks more than {limit} region centres: use --method classical, or fewer regions"
    )]
    TooManyRegions {
        /// Distinct labels.
        regions: usize,
        /// Most region centres tracked (regions times pixels).
        limit: usize,
        /// Image width.
        width: usize,
        /// Image height.
        height: usize,
    },
    /// More shards than samples in a batch.
    #[error("{shards} shards of a batch of {batch}: a shard needs at least one sample")]
    TooManyShards {
        /// Shards asked for.
        shards: usize,
        /// Samples per batch.
        batch: usize,
    },
    /// An image of the wrong size for the model.
    #[error("image {index} has {got} values; the model reads {side}x{side} = {expected}")]
    ImageSize {
        /// Position in the batch.
        index: usize,
        /// Values given.
        got: usize,
        /// Values expected (`side²`).
        expected: usize,
        /// The model's image side.
        side: usize,
    },
    /// A buffer of the wrong length for the model or its last forward pass.
    #[error("{got} {what} given for the {expected} {of}")]
    Length {
        /// What was given ("parameters", "S gradients").
        what: &'static str,
        /// How many were given.
        got: usize,
        /// How many are needed.
        expected: usize,
        /// What they are for ("parameters of the model").
        of: &'static str,
    },
    /// A gradient of the wrong shape for the last forward pass.
    #[error("{what} is {got:?}, the last forward pass needs {expected:?} ({layout})")]
    Shape {
        /// The gradient ("∂L/∂vertices").
        what: &'static str,
        /// Its shape.
        got: (usize, usize),
        /// The shape needed.
        expected: (usize, usize),
        /// How that shape is laid out ("samples·n × 2").
        layout: &'static str,
    },
    /// A backward pass called before any forward pass.
    #[error("{0} before a forward pass")]
    NoForward(&'static str),
    /// Training produced a non-finite loss or gradient.
    #[error("non-finite {what} at step {step}; the last good checkpoint is kept")]
    NonFinite {
        /// Step number.
        step: u64,
        /// "loss" or "gradient".
        what: &'static str,
    },
    /// An output directory could not be created (often: a file of that name exists).
    #[error("cannot create the directory {path}: {source} (is there a file of that name?)")]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// A new run was asked for in a directory that holds one.
    #[error("{} holds a run ({file}); pass --resume to continue it or --force to start over", dir.display())]
    RunExists {
        /// The run directory.
        dir: PathBuf,
        /// The file that shows it holds a run.
        file: &'static str,
    },
    /// A run to resume has no checkpoint.
    #[error("--resume: {} has no checkpoint to continue", dir.display())]
    NothingToResume {
        /// The run directory.
        dir: PathBuf,
    },
    /// Resuming with fields that would change what the run is.
    #[error("--resume continues the run as it was defined; refused: {}. Start a new run in another --out (or --force) to change them", refused.join(", "))]
    ResumeRefused {
        /// Each refused field with its value given and the run's.
        refused: Vec<String>,
    },
    /// Resuming with a last step below the step the run has completed.
    #[error("--steps {steps} is below the run's completed step {done}")]
    StepsBelowRun {
        /// The last step asked for.
        steps: u64,
        /// The run's completed step.
        done: u64,
    },
    /// The vendored data was not found.
    #[error("{} not found (looked in {}): the MNIST files are vendored in the source repository's data/mnist; run inside a clone, set MESHFORMER_DATA to that directory, or pass the files' paths (--images/--data)", path.display(), looked.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "))]
    DataNotFound {
        /// The path asked for.
        path: PathBuf,
        /// Where it was looked for.
        looked: Vec<PathBuf>,
    },
    /// From the rasterizer.
    #[error(transparent)]
    Raster(#[from] soft_raster::RasterError),
    /// From the triangulation and scores.
    #[error(transparent)]
    Delaunay(#[from] soft_delaunay::DelaunayError),
    /// From the classical mesher.
    #[error(transparent)]
    Contour(#[from] contour_mesh::ContourError),
    /// From the metrics.
    #[error(transparent)]
    Metrics(#[from] mesh_metrics::MetricsError),
    /// An output exists and overwriting was not asked for.
    #[error("{path} exists; pass --force to overwrite it")]
    Exists {
        /// The existing file.
        path: PathBuf,
    },
    /// A description could not be written or read as JSON.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A safetensors buffer could not be built or read.
    #[error("safetensors: {0}")]
    SafeTensors(#[from] safetensors::SafeTensorError),
    /// The processes of a distributed run do not hold the same run.
    #[error("the processes of this run disagree: {0}")]
    Disagree(String),
    /// The worker thread pool could not be started.
    #[error("thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
}

/// `Display` and `FromStr` by a type's `name()` over its `ALL`, so that every list of
/// choices (the command line's, error messages, reports) reads one table.
macro_rules! named {
    ($t:ty, $what:literal) => {
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
        impl std::str::FromStr for $t {
            type Err = $crate::Error;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                <$t>::ALL
                    .iter()
                    .copied()
                    .find(|v| v.name().eq_ignore_ascii_case(s))
                    .ok_or_else(|| $crate::Error::UnknownName {
                        what: $what,
                        got: s.to_string(),
                        expected: <$t>::ALL
                            .iter()
                            .map(|v| v.name())
                            .collect::<Vec<_>>()
                            .join(", "),
                    })
            }
        }
    };
}
pub(crate) use named;

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
