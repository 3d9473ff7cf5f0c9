//! The model's parameters by name: created with our seeded initialisation
//! or taken from a checkpoint, kept in creation order, and written to or
//! read from safetensors with string metadata.
//!
//! Ours rather than candle-nn's `VarMap`: its initialisation draws from
//! candle's unseedable generator, and its files carry no metadata.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor, Var};

use gestadapt_dataset::rng::Rng;

/// A checkpoint or parameter that cannot be made, read or written.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a safetensors file: {message}", path.display())]
    Format { path: PathBuf, message: String },
    #[error("{}: no tensor `{name}` (the checkpoint is of another model)", path.display())]
    Missing { path: PathBuf, name: String },
    #[error("{}: tensor `{name}` has shape {found:?}, the model needs {wanted:?}", path.display())]
    Shape {
        path: PathBuf,
        name: String,
        found: Vec<usize>,
        wanted: Vec<usize>,
    },
    #[error("{}: tensor `{name}` holds {value} at element {index}; a checkpoint must hold finite numbers only (its run diverged, or the file is damaged)", path.display())]
    NonFinite {
        path: PathBuf,
        name: String,
        index: usize,
        /// The value as read (`NaN`, `inf` or `-inf`).
        value: String,
    },
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// A layer (or parameter) made, or why it could not be.
pub type Made<T> = Result<T, ParamsError>;

/// How a new parameter starts.
#[derive(Clone, Copy, Debug)]
pub enum Init {
    /// U(−a, a): PyTorch's default for linear and conv layers, a = 1/√fan_in.
    Uniform(f64),
    /// N(0, σ²).
    Normal(f64),
    Constant(f64),
}

/// Where new parameters come from.
enum Source {
    Fresh(Rng),
    Loaded {
        path: PathBuf,
        tensors: HashMap<String, Tensor>,
    },
}

/// Every parameter of a model, by name, in the order the model made them.
///
/// Trainable parameters are candle `Var`s, so every forward pass through
/// them records the graph for `backward`. A frozen store (for sampling)
/// hands out plain tensors instead: no graph is kept, and nothing can
/// train them.
pub struct Params {
    dtype: DType,
    device: Device,
    source: Source,
    frozen: bool,
    vars: Vec<(String, Var)>,
    /// Names and sizes of what a frozen store handed out.
    made: Vec<(String, usize)>,
}

impl Params {
    /// Parameters initialised from `rng` (each drawn in creation order).
    pub fn fresh(rng: Rng, dtype: DType, device: &Device) -> Params {
        Params {
            dtype,
            device: device.clone(),
            source: Source::Fresh(rng),
            frozen: false,
            vars: Vec::new(),
            made: Vec::new(),
        }
    }

    /// Like [`Params::fresh`], but frozen (a model only run forward, e.g.
    /// timed untrained).
    pub fn fresh_frozen(rng: Rng, dtype: DType, device: &Device) -> Params {
        Params {
            frozen: true,
            ..Params::fresh(rng, dtype, device)
        }
    }

    /// Parameters taken by name from `tensors` (read from `path`).
    pub fn loaded(
        path: &Path,
        tensors: HashMap<String, Tensor>,
        dtype: DType,
        device: &Device,
    ) -> Params {
        Params {
            dtype,
            device: device.clone(),
            source: Source::Loaded {
                path: path.to_path_buf(),
                tensors,
            },
            frozen: false,
            vars: Vec::new(),
            made: Vec::new(),
        }
    }

    /// Like [`Params::loaded`], but frozen: the model only runs forward.
    pub fn frozen(
        path: &Path,
        tensors: HashMap<String, Tensor>,
        dtype: DType,
        device: &Device,
    ) -> Params {
        Params {
            frozen: true,
            ..Params::loaded(path, tensors, dtype, device)
        }
    }

    pub fn dtype(&self) -> DType {
        self.dtype
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The parameter `name` of `shape`: drawn with `init`, or the stored one.
    pub fn get(&mut self, name: &str, shape: &[usize], init: Init) -> Result<Tensor, ParamsError> {
        assert!(
            self.names().all(|n| n != name),
            "parameter `{name}` made twice"
        );
        let tensor = match &mut self.source {
            Source::Fresh(rng) => {
                let n: usize = shape.iter().product();
                let values: Vec<f32> = match init {
                    Init::Uniform(a) => (0..n)
                        .map(|_| ((2.0 * rng.uniform() - 1.0) * a) as f32)
                        .collect(),
                    Init::Normal(sigma) => rng
                        .normals(n)
                        .into_iter()
                        .map(|v| v * sigma as f32)
                        .collect(),
                    Init::Constant(c) => vec![c as f32; n],
                };
                Tensor::from_vec(values, shape, &self.device)?.to_dtype(self.dtype)?
            }
            Source::Loaded { path, tensors } => {
                let found = tensors.get(name).ok_or_else(|| ParamsError::Missing {
                    path: path.clone(),
                    name: name.to_string(),
                })?;
                if found.dims() != shape {
                    return Err(ParamsError::Shape {
                        path: path.clone(),
                        name: name.to_string(),
                        found: found.dims().to_vec(),
                        wanted: shape.to_vec(),
                    });
                }
                found.to_device(&self.device)?.to_dtype(self.dtype)?
            }
        };
        if self.frozen {
            self.made.push((name.to_string(), tensor.elem_count()));
            return Ok(tensor);
        }
        let var = Var::from_tensor(&tensor)?;
        let handle = var.as_tensor().clone();
        self.vars.push((name.to_string(), var));
        Ok(handle)
    }

    /// The trainable parameters in creation order (none when frozen).
    pub fn vars(&self) -> &[(String, Var)] {
        &self.vars
    }

    /// Names of every parameter made, in creation order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        let trainable = self.vars.iter().map(|(n, _)| n.as_str());
        trainable.chain(self.made.iter().map(|(n, _)| n.as_str()))
    }

    /// How many numbers the parameters hold.
    pub fn count(&self) -> usize {
        let trainable: usize = self.vars.iter().map(|(_, v)| v.elem_count()).sum();
        trainable + self.made.iter().map(|(_, n)| n).sum::<usize>()
    }
}

/// Writes `tensors` with `metadata` to `path` as safetensors, atomically.
pub fn save(
    path: &Path,
    tensors: &[(String, Tensor)],
    metadata: HashMap<String, String>,
) -> Result<(), ParamsError> {
    let tensors: Vec<(String, Tensor)> = tensors
        .iter()
        .map(|(n, t)| Ok((n.clone(), t.to_device(&Device::Cpu)?.contiguous()?)))
        .collect::<Result<_, candle_core::Error>>()?;
    let bytes =
        safetensors::serialize(tensors.iter().map(|(n, t)| (n.as_str(), t)), Some(metadata))
            .map_err(|e| ParamsError::Format {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
    gestadapt_formats::atomic::write(path, &bytes).map_err(|source| ParamsError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A safetensors file's tensors by name and its string metadata.
pub type Stored = (HashMap<String, Tensor>, HashMap<String, String>);

/// Reads a safetensors file: its tensors (on the CPU) and its metadata.
pub fn load(path: &Path) -> Result<Stored, ParamsError> {
    let bytes = std::fs::read(path).map_err(|source| ParamsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let format = |message: String| ParamsError::Format {
        path: path.to_path_buf(),
        message,
    };
    let (_, header) =
        safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| format(e.to_string()))?;
    let metadata = header.metadata().clone().unwrap_or_default();
    check_finite(path, &bytes)?;
    let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu)
        .map_err(|e| format(e.to_string()))?;
    Ok((tensors, metadata))
}

/// Every floating-point value of a safetensors file is finite: one pass
/// over the stored bytes, before any tensor is made. A NaN or infinite
/// weight or optimiser moment would otherwise be trained on, or sampled
/// with, silently. The first bad value (tensors in name order) is named.
fn check_finite(path: &Path, bytes: &[u8]) -> Result<(), ParamsError> {
    use safetensors::Dtype;
    let file = safetensors::SafeTensors::deserialize(bytes).map_err(|e| ParamsError::Format {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut tensors: Vec<_> = file.iter().collect();
    tensors.sort_unstable_by(|a, b| a.0.cmp(b.0));
    for (name, view) in tensors {
        let data = view.data();
        // (index, value) of the first non-finite element, by dtype.
        let bad = match view.dtype() {
            Dtype::F32 => data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .enumerate()
                .find(|(_, v)| !v.is_finite())
                .map(|(i, v)| (i, f64::from(v))),
            Dtype::F64 => data
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                .enumerate()
                .find(|(_, v)| !v.is_finite()),
            // Half floats: all-ones exponent is ±inf or NaN.
            Dtype::F16 | Dtype::BF16 => {
                let exponent: u16 = if view.dtype() == Dtype::F16 {
                    0x7c00
                } else {
                    0x7f80
                };
                data.chunks_exact(2)
                    .map(|c| u16::from_le_bytes([c[0], c[1]]))
                    .enumerate()
                    .find(|(_, b)| b & exponent == exponent)
                    .map(|(i, b)| {
                        let infinite = b & !(exponent | 0x8000) == 0;
                        let negative = b & 0x8000 != 0;
                        let v = match (infinite, negative) {
                            (false, _) => f64::NAN,
                            (true, false) => f64::INFINITY,
                            (true, true) => f64::NEG_INFINITY,
                        };
                        (i, v)
                    })
            }
            _ => None,
        };
        if let Some((index, value)) = bad {
            return Err(ParamsError::NonFinite {
                path: path.to_path_buf(),
                name: name.to_string(),
                index,
                value: value.to_string(),
            });
        }
    }
    Ok(())
}

/// Only the string metadata of a safetensors file, from its header: the
/// tensors are not read (a `paper` checkpoint is ~400 MB).
pub fn load_metadata(path: &Path) -> Result<HashMap<String, String>, ParamsError> {
    use std::io::Read;
    let io = |source| ParamsError::Io {
        path: path.to_path_buf(),
        source,
    };
    let format = |message: String| ParamsError::Format {
        path: path.to_path_buf(),
        message,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut size = [0u8; 8];
    file.read_exact(&mut size).map_err(io)?;
    let size = u64::from_le_bytes(size);
    let length = file.metadata().map_err(io)?.len();
    if size > length.saturating_sub(8) || size > 100 << 20 {
        return Err(format(format!(
            "a header of {size} bytes in a {length}-byte file"
        )));
    }
    let mut header = vec![0u8; size as usize];
    file.read_exact(&mut header).map_err(io)?;
    let header: serde_json::Value =
        serde_json::from_slice(&header).map_err(|e| format(format!("header: {e}")))?;
    Ok(match header.get("__metadata__") {
        Some(m) => {
            serde_json::from_value(m.clone()).map_err(|e| format(format!("metadata: {e}")))?
        }
        None => HashMap::new(),
    })
}

/// The JSON metadata of a stored file under `key` ("gestadapt"), whose
/// `schema` field must be `schema`; `what` names the kind of file in the
/// message ("a gestadapt checkpoint").
pub fn read_meta<T: serde::de::DeserializeOwned>(
    metadata: &HashMap<String, String>,
    key: &str,
    schema: &str,
    what: &str,
) -> Result<T, String> {
    let text = metadata
        .get(key)
        .ok_or_else(|| format!("not {what} (no `{key}` metadata)"))?;
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| format!("metadata: {e}"))?;
    let found = value["schema"].as_str().unwrap_or("none");
    if found != schema {
        return Err(format!("schema {found} (this gestadapt reads {schema})"));
    }
    serde_json::from_value(value).map_err(|e| format!("metadata: {e}"))
}

/// The stored tensor `name`, taken out of `tensors`, as f32 values.
pub fn take_vector(tensors: &mut HashMap<String, Tensor>, name: &str) -> Result<Vec<f32>, String> {
    tensors
        .remove(name)
        .ok_or_else(|| format!("no `{name}`"))?
        .to_dtype(DType::F32)
        .and_then(|t| t.flatten_all()?.to_vec1::<f32>())
        .map_err(|e| format!("`{name}`: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_set_loads_bit_for_bit_with_its_metadata() {
        let mut params = Params::fresh(Rng::new(5), DType::F32, &Device::Cpu);
        let a = params.get("a.w", &[3, 4], Init::Uniform(0.5)).unwrap();
        let b = params.get("b", &[7], Init::Normal(2.0)).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.safetensors");
        let tensors: Vec<(String, Tensor)> = params
            .vars()
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect();
        let metadata = HashMap::from([("step".to_string(), "12".to_string())]);
        save(&path, &tensors, metadata.clone()).unwrap();
        let (read, meta) = load(&path).unwrap();
        assert_eq!(meta, metadata);
        // The header alone gives the same metadata.
        assert_eq!(load_metadata(&path).unwrap(), metadata);
        let mut again = Params::loaded(&path, read, DType::F32, &Device::Cpu);
        let a2 = again.get("a.w", &[3, 4], Init::Constant(0.0)).unwrap();
        let b2 = again.get("b", &[7], Init::Constant(0.0)).unwrap();
        let bits = |t: &Tensor| -> Vec<u32> {
            t.flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        assert_eq!(bits(&a), bits(&a2));
        assert_eq!(bits(&b), bits(&b2));
        assert!(bits(&a).iter().all(|&x| f32::from_bits(x).abs() <= 0.5));

        let wrong = again.get("c", &[1], Init::Constant(0.0)).unwrap_err();
        assert!(wrong.to_string().contains("no tensor `c`"), "{wrong}");
        let (read, _) = load(&path).unwrap();
        let mut shaped = Params::loaded(&path, read, DType::F32, &Device::Cpu);
        let err = shaped.get("a.w", &[4, 3], Init::Constant(0.0)).unwrap_err();
        assert!(err.to_string().contains("has shape [3, 4]"), "{err}");
    }

    #[test]
    fn a_non_finite_value_in_any_tensor_is_refused_naming_the_file_and_the_tensor() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.safetensors");
        let cpu = &Device::Cpu;
        let good = Tensor::from_slice(&[1f32, -2.0, 3.0], 3, cpu).unwrap();
        for (value, shown) in [
            (f32::NAN, "NaN"),
            (f32::INFINITY, "inf"),
            (f32::NEG_INFINITY, "-inf"),
        ] {
            let bad = Tensor::from_slice(&[0f32, 1.0, 2.0, value, 4.0], 5, cpu).unwrap();
            for (dtype, name) in [(DType::F32, "adam_v/block.w"), (DType::F64, "model/x")] {
                let tensors = vec![
                    ("model/a".to_string(), good.clone()),
                    (name.to_string(), bad.to_dtype(dtype).unwrap()),
                ];
                save(&path, &tensors, HashMap::new()).unwrap();
                let err = load(&path).unwrap_err().to_string();
                assert_eq!(
                    err,
                    format!(
                        "{}: tensor `{name}` holds {shown} at element 3; a checkpoint must hold \
                         finite numbers only (its run diverged, or the file is damaged)",
                        path.display()
                    )
                );
            }
            // Half floats too.
            for dtype in [DType::F16, DType::BF16] {
                let tensors = vec![("h".to_string(), bad.to_dtype(dtype).unwrap())];
                save(&path, &tensors, HashMap::new()).unwrap();
                let err = load(&path).unwrap_err().to_string();
                assert!(
                    err.contains(&format!("`h` holds {shown} at element 3")),
                    "{err}"
                );
            }
        }
        // Finite values at the edges of the range load.
        let edges = Tensor::from_slice(&[f32::MAX, f32::MIN, f32::MIN_POSITIVE, 0.0], 4, cpu);
        save(&path, &[("e".to_string(), edges.unwrap())], HashMap::new()).unwrap();
        assert!(load(&path).is_ok());
    }

    #[test]
    fn a_file_that_is_not_safetensors_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.safetensors");
        std::fs::write(&path, b"not a checkpoint").unwrap();
        let err = load(&path).unwrap_err().to_string();
        assert!(
            err.contains("bad.safetensors") && err.contains("not a safetensors"),
            "{err}"
        );
    }
}
