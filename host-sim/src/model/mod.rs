//! Model files: safetensors with PyTorch names and OIHW layouts, the `Config` in the
//! metadata, validated tensor by tensor against the core's layer table.

pub mod config_json;

use std::collections::{BTreeMap, HashMap};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use urs_core::network::{for_each_layer, Act, LayerSpec};
use urs_core::Config;

pub use config_json::{config_from_json, config_to_json};

/// Why a model file was refused. Every message is one line.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelError {
    NotSafetensors(String),
    NoConfig,
    BadConfig(String),
    MissingTensor(String),
    UnexpectedTensor(String),
    Shape { name: String, found: Vec<usize>, expected: Vec<usize> },
    Dtype { name: String, found: String },
    NonFinite(String),
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModelError::NotSafetensors(e) => write!(f, "not a safetensors file ({e})"),
            ModelError::NoConfig => write!(f, "safetensors metadata has no `urs_config` entry"),
            ModelError::BadConfig(e) => write!(f, "model config: {e}"),
            ModelError::MissingTensor(n) => write!(f, "model lacks tensor `{n}`"),
            ModelError::UnexpectedTensor(n) => {
                write!(f, "model has tensor `{n}`, which the config does not define (unfolded BatchNorm?)")
            }
            ModelError::Shape { name, found, expected } => {
                write!(f, "tensor `{name}` has shape {found:?} but the config implies {expected:?}")
            }
            ModelError::Dtype { name, found } => write!(f, "tensor `{name}` has dtype {found}; expected F32, F16 or F64"),
            ModelError::NonFinite(n) => write!(f, "tensor `{n}` holds NaN or infinite values"),
        }
    }
}

impl std::error::Error for ModelError {}

/// A float model: config plus every tensor as f32.
#[derive(Clone, Debug)]
pub struct Model {
    pub config: Config,
    /// Short name, shown in every output.
    pub name: String,
    /// Where the weights come from: `trained: …` or `seeded: …`.
    pub origin: String,
    pub tensors: HashMap<String, Vec<f32>>,
}

/// Expected tensors of a config: name → shape.
pub fn expected_tensors(cfg: &Config) -> BTreeMap<String, Vec<usize>> {
    let mut out = BTreeMap::new();
    for_each_layer(cfg, |l| {
        let (s, n) = l.weight_shape();
        out.insert(format!("{}.weight", l.name), s[..n].to_vec());
        out.insert(format!("{}.bias", l.name), vec![l.c_out]);
    });
    out
}

/// The default seed of the documented initialisation.
pub const DEFAULT_SEED: u64 = 0x5552_5354_4552_454f;

/// SplitMix64: tiny, documented, identical in every language.
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1), from the top 24 bits.
    pub fn next_signed(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 23) as f32) - 1.0
    }
}

/// Output layers whose values are residual updates or gate logits: initialised 10× smaller
/// so an untrained network stays near its coarse estimate instead of diverging.
fn is_residual_output(l: &LayerSpec) -> bool {
    [".head2", ".unc", ".off", "mono.out", "mutual.stereo1", "mutual.mono1", "dem.slant"]
        .iter()
        .any(|s| l.name.ends_with(s))
}

/// What `train/export.py` appends to the origin of a model trained with `U ≡ 0`.
pub const ZERO_UNCERTAINTY_MARK: &str = "U forced to 0";

impl Model {
    /// Whether the model was trained with the uncertainty forced to 0 (the UGRSM ablation,
    /// `train.py --zero-unc`): its uncertainty heads never learned, so it must run with
    /// `U ≡ 0` (plain coarse-to-fine), as it was trained.
    pub fn trained_with_zero_uncertainty(&self) -> bool {
        self.origin.contains(ZERO_UNCERTAINTY_MARK)
    }

    /// Deterministic seeded initialisation (docs/MODEL-FILES.md): layers in table order, each
    /// weight `U(−a, a)` from one SplitMix64 stream, `a = sqrt(6 / fan_in)` before a ReLU,
    /// `sqrt(3 / fan_in)` for linear outputs, ×0.1 for residual heads; biases 0.
    pub fn seeded(config: Config, seed: u64) -> Model {
        let mut rng = SplitMix64(seed);
        let mut tensors = HashMap::new();
        for_each_layer(&config, |l| {
            let fan_in = l.weight_len() / l.c_out;
            let mut a = if l.act == Act::Relu { (6.0 / fan_in as f32).sqrt() } else { (3.0 / fan_in as f32).sqrt() };
            if is_residual_output(l) {
                a *= 0.1;
            }
            let w: Vec<f32> = (0..l.weight_len()).map(|_| a * rng.next_signed()).collect();
            tensors.insert(format!("{}.weight", l.name), w);
            tensors.insert(format!("{}.bias", l.name), vec![0.0; l.c_out]);
        });
        Model {
            config,
            name: format!("urs-tiny-seeded-{seed:016x}"),
            origin: format!("seeded: SplitMix64 seed {seed:#018x}, untrained — outputs are not meaningful disparities"),
            tensors,
        }
    }

    pub fn is_trained(&self) -> bool {
        self.origin.starts_with("trained")
    }

    pub fn weight(&self, layer: &str) -> &[f32] {
        &self.tensors[&format!("{layer}.weight")]
    }

    pub fn bias(&self, layer: &str) -> &[f32] {
        &self.tensors[&format!("{layer}.bias")]
    }

    /// Parses and validates a safetensors model.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Model, ModelError> {
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(|e| ModelError::NotSafetensors(e.to_string()))?;
        let st = SafeTensors::deserialize(bytes).map_err(|e| ModelError::NotSafetensors(e.to_string()))?;
        let md = meta.metadata().clone().unwrap_or_default();
        let cfg_text = md.get("urs_config").ok_or(ModelError::NoConfig)?;
        let cfg_json: serde_json::Value =
            serde_json::from_str(cfg_text).map_err(|e| ModelError::BadConfig(format!("not JSON: {e}")))?;
        let config = config_from_json(&cfg_json).map_err(ModelError::BadConfig)?;
        let expected = expected_tensors(&config);
        for name in st.names() {
            if !expected.contains_key(name.as_str()) {
                return Err(ModelError::UnexpectedTensor(name.clone()));
            }
        }
        let mut tensors = HashMap::new();
        for (name, shape) in &expected {
            let t = st.tensor(name).map_err(|_| ModelError::MissingTensor(name.clone()))?;
            if t.shape() != shape.as_slice() {
                return Err(ModelError::Shape { name: name.clone(), found: t.shape().to_vec(), expected: shape.clone() });
            }
            let data = decode_floats(&t).ok_or_else(|| ModelError::Dtype { name: name.clone(), found: format!("{:?}", t.dtype()) })?;
            if data.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::NonFinite(name.clone()));
            }
            tensors.insert(name.clone(), data);
        }
        let name = md.get("urs_name").cloned().unwrap_or_else(|| "unnamed".into());
        let origin = md.get("urs_origin").cloned().unwrap_or_else(|| "unknown origin".into());
        Ok(Model { config, name, origin, tensors })
    }

    /// Writes the model as safetensors (f32, little-endian) with the config in the metadata.
    pub fn to_safetensors(&self) -> Vec<u8> {
        let expected = expected_tensors(&self.config);
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = expected
            .iter()
            .map(|(n, s)| (n.clone(), s.clone(), self.tensors[n].iter().flat_map(|v| v.to_le_bytes()).collect()))
            .collect();
        let views: Vec<(String, TensorView)> = bytes
            .iter()
            .map(|(n, s, b)| (n.clone(), TensorView::new(Dtype::F32, s.clone(), b).expect("shape and byte length agree")))
            .collect();
        let mut md = HashMap::new();
        md.insert("urs_config".to_string(), config_to_json(&self.config).to_string());
        md.insert("urs_name".to_string(), self.name.clone());
        md.insert("urs_origin".to_string(), self.origin.clone());
        md.insert("format".to_string(), "pt".to_string());
        safetensors::tensor::serialize(views, &Some(md)).expect("serialising in-memory tensors")
    }
}

fn decode_floats(t: &TensorView) -> Option<Vec<f32>> {
    let d = t.data();
    match t.dtype() {
        Dtype::F32 => Some(d.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()),
        Dtype::F64 => Some(d.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32).collect()),
        Dtype::F16 => Some(d.chunks_exact(2).map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32()).collect()),
        _ => None,
    }
}

/// The embedded default model compiled into the binary (`models/default.safetensors`).
pub const DEFAULT_MODEL_BYTES: &[u8] = include_bytes!("../../../models/default.safetensors");

/// The embedded default model's firmware blobs (made by `host-sim quantize` from it; a test
/// checks they are what quantising the embedded float model gives today).
pub const DEFAULT_INT8_BLOB: &[u8] = include_bytes!("../../../models/default.int8.urs");
pub const DEFAULT_FP16_BLOB: &[u8] = include_bytes!("../../../models/default.fp16.urs");

pub fn default_model() -> Result<Model, ModelError> {
    Model::from_safetensors(DEFAULT_MODEL_BYTES)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_model_round_trips_through_safetensors() {
        let m = Model::seeded(Config::DEFAULT, 7);
        let bytes = m.to_safetensors();
        let back = Model::from_safetensors(&bytes).unwrap();
        assert_eq!(back.config, m.config);
        assert_eq!(back.tensors, m.tensors);
        assert!(back.origin.starts_with("seeded"));
    }

    #[test]
    fn seeded_init_is_deterministic_and_seed_dependent() {
        let a = Model::seeded(Config::DEFAULT, 1);
        let b = Model::seeded(Config::DEFAULT, 1);
        let c = Model::seeded(Config::DEFAULT, 2);
        assert_eq!(a.tensors, b.tensors);
        assert_ne!(a.weight("fnet.stem"), c.weight("fnet.stem"));
    }

    #[test]
    fn garbage_and_truncated_files_are_refused() {
        assert!(matches!(Model::from_safetensors(b"hello"), Err(ModelError::NotSafetensors(_))));
        let bytes = Model::seeded(Config::DEFAULT, 1).to_safetensors();
        let cut = &bytes[..bytes.len() - 100];
        assert!(matches!(Model::from_safetensors(cut), Err(ModelError::NotSafetensors(_))));
    }

    #[test]
    fn missing_extra_and_misshapen_tensors_are_refused() {
        let m = Model::seeded(Config::DEFAULT, 1);
        let mut drop = m.clone();
        drop.tensors.remove("gru8.convz.weight");
        // to_safetensors writes the expected set, so build the file by hand.
        let write = |tensors: &HashMap<String, (Vec<usize>, Vec<f32>)>, cfg: &Config| {
            let bytes: Vec<(String, Vec<usize>, Vec<u8>)> =
                tensors.iter().map(|(n, (s, d))| (n.clone(), s.clone(), d.iter().flat_map(|v| v.to_le_bytes()).collect())).collect();
            let views: Vec<(String, TensorView)> =
                bytes.iter().map(|(n, s, b)| (n.clone(), TensorView::new(Dtype::F32, s.clone(), b).unwrap())).collect();
            let mut md = HashMap::new();
            md.insert("urs_config".to_string(), config_to_json(cfg).to_string());
            safetensors::tensor::serialize(views, &Some(md)).unwrap()
        };
        let full: HashMap<String, (Vec<usize>, Vec<f32>)> =
            expected_tensors(&m.config).into_iter().map(|(n, s)| (n.clone(), (s, m.tensors[&n].clone()))).collect();
        let mut missing = full.clone();
        missing.remove("gru8.convz.weight");
        assert_eq!(Model::from_safetensors(&write(&missing, &m.config)).unwrap_err(), ModelError::MissingTensor("gru8.convz.weight".into()));
        let mut extra = full.clone();
        extra.insert("fnet.stem.bn.running_mean".into(), (vec![16], vec![0.0; 16]));
        assert!(matches!(Model::from_safetensors(&write(&extra, &m.config)), Err(ModelError::UnexpectedTensor(_))));
        // Config says 24 hidden at 1/4 while the tensors were made for 16.
        let mut cfg = m.config;
        cfg.stages[2].hidden = 24;
        assert!(matches!(Model::from_safetensors(&write(&full, &cfg)), Err(ModelError::Shape { .. })));
        let mut nan = full.clone();
        nan.get_mut("dem.slant.bias").unwrap().1[0] = f32::NAN;
        assert!(matches!(Model::from_safetensors(&write(&nan, &m.config)), Err(ModelError::NonFinite(_))));
    }

    #[test]
    fn embedded_default_model_loads() {
        let m = default_model().unwrap();
        m.config.validate().unwrap();
        assert!(!m.name.is_empty());
    }
}

/// The tensor table of a config as it appears in `docs/MODEL-FILES.md`.
pub fn tensor_table_markdown(cfg: &Config) -> String {
    let mut s = String::from("| tensor | shape | module | conv | act |\n|---|---|---|---|---|\n");
    for_each_layer(cfg, |l| {
        let (sh, n) = l.weight_shape();
        let shape: Vec<String> = sh[..n].iter().map(|v| v.to_string()).collect();
        let kind = format!(
            "{}{}×{}{} s{} g{}",
            if l.is_3d { "3D " } else { "" },
            l.kernel,
            l.kernel,
            if l.is_3d { format!("×{}", l.kernel) } else { String::new() },
            l.stride,
            l.groups
        );
        let act = if l.act == Act::Relu { "relu" } else { "linear" };
        s.push_str(&format!("| `{}.weight` | {} | {} | {} | {} |\n", l.name, shape.join("×"), l.module.name(), kind, act));
        s.push_str(&format!("| `{}.bias` | {} | {} | | |\n", l.name, l.c_out, l.module.name()));
    });
    s
}
