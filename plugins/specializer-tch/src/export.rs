//! Export of specializer networks as a `safetensors` file that PyTorch users
//! open with `safetensors.torch.load_file` (see docs/tch.md for loading it
//! into `torch.nn.Sequential`).
//!
//! Layout of the file: for network `i` (backend index) and layer `k` (input
//! side first), `net{i}.layer{k}.weight` is `[out, in]` and
//! `net{i}.layer{k}.bias` is `[out]`, float64, exactly `nn.Linear`'s
//! convention; hidden layers are followed by ReLU, the last is linear. The
//! header's metadata says so in words and per network gives the widths
//! (`net{i}.widths`, e.g. `60,100,50,20,5`) and, when the caller names them,
//! a label (`net{i}.label`, e.g. `pick[0]`).
//!
//! The export reads through [`SpecializerBackend`], so it writes any
//! backend's networks (the flat layout is backend-independent).

use std::collections::HashMap;
use std::path::Path;

use metatamp_plugin_api::{BackendError, SpecializerBackend};
use safetensors::tensor::{Dtype, TensorView};

/// The tensor names of network `net` with `layers` layers: `(weight, bias)` per layer.
pub fn tensor_names(net: usize, layers: usize) -> Vec<(String, String)> {
    (0..layers).map(|k| (format!("net{net}.layer{k}.weight"), format!("net{net}.layer{k}.bias"))).collect()
}

/// Writes every network of `backend` to `path` (see the module docs).
/// `labels` is empty or names each network (one per network).
pub fn export_safetensors(backend: &dyn SpecializerBackend, path: &Path, labels: &[String]) -> Result<(), BackendError> {
    let n = backend.num_networks();
    if !labels.is_empty() && labels.len() != n {
        return Err(BackendError::new(format!(
            "export to {}: {} labels given for {n} networks (give one per network, or none)",
            path.display(),
            labels.len()
        )));
    }
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), "metatamp-specializers".to_string());
    meta.insert(
        "architecture".to_string(),
        "per network: Linear layers in order (weight [out, in], bias [out]), ReLU after every layer but the last"
            .to_string(),
    );
    meta.insert("networks".to_string(), n.to_string());
    // Bytes of every tensor, kept alive until the file is written.
    let mut blobs: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for i in 0..n {
        let spec = backend.spec(i)?;
        let mut p = vec![0.0; backend.num_params(i)?];
        backend.get_params(i, &mut p)?;
        let widths = spec.widths();
        meta.insert(format!("net{i}.widths"), widths.iter().map(|w| w.to_string()).collect::<Vec<_>>().join(","));
        if let Some(l) = labels.get(i) {
            meta.insert(format!("net{i}.label"), l.clone());
        }
        let mut off = 0;
        for (k, (wname, bname)) in tensor_names(i, widths.len() - 1).into_iter().enumerate() {
            let (wi, wo) = (widths[k], widths[k + 1]);
            let bytes = |v: &[f64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
            blobs.push((wname, vec![wo, wi], bytes(&p[off..off + wi * wo])));
            off += wi * wo;
            blobs.push((bname, vec![wo], bytes(&p[off..off + wo])));
            off += wo;
        }
    }
    let mut views = Vec::with_capacity(blobs.len());
    for (name, shape, data) in &blobs {
        let v = TensorView::new(Dtype::F64, shape.clone(), data)
            .map_err(|e| BackendError::new(format!("export to {}: tensor {name}: {e:?}", path.display())))?;
        views.push((name.as_str(), v));
    }
    safetensors::tensor::serialize_to_file(views, &Some(meta), path)
        .map_err(|e| BackendError::new(format!("export to {}: cannot write the safetensors file: {e:?}", path.display())))
}
