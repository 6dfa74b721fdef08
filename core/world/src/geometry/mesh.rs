//! Triangle-mesh file readers (STL via `stl_io`, Wavefront OBJ via `tobj`): a
//! loader at the edge of the geometry code. It only turns a file into vertices
//! and triangles; what a mesh means for collision (its convex hull) is decided
//! by the caller (see `robot::urdf`).
//!
//! Limitations:
//! - Formats: `.stl` (ASCII or binary) and `.obj`, chosen by file extension
//!   (case-insensitive). DAE/Collada, glTF, PLY and others are refused with
//!   [`MeshError::UnsupportedFormat`].
//! - OBJ: every object/group in the file is merged into one mesh; faces with
//!   more than three vertices are fan-triangulated by `tobj`; materials,
//!   normals and texture coordinates are ignored (`.mtl` files are not read).
//! - STL: per-facet normals are ignored; vertices are merged exactly as
//!   `stl_io` merges them (bit-identical positions).
//! - Values are read as `f32` by both crates and widened to `f64`.
//! - No repair: the mesh is not checked for holes, orientation or degenerate
//!   faces (a convex hull does not need any of that).
//! - An empty mesh (no triangles) is an error, since nothing could collide.

use std::io::BufReader;
use std::path::{Path, PathBuf};

use super::{Pt3, Vec3};

/// An indexed triangle mesh in its file's coordinates (after `scale`).
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    pub vertices: Vec<Pt3>,
    pub indices: Vec<[u32; 3]>,
    /// Vertex ranges of the file's objects (OBJ `o`/`g` groups, in file
    /// order; one range for STL). Lets a caller build one convex piece per
    /// object when the author decomposed the mesh.
    pub objects: Vec<std::ops::Range<usize>>,
}

/// Why a mesh file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("cannot open mesh file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "mesh file {} has an unsupported format (extension {extension:?}); supported are .stl and .obj",
        path.display()
    )]
    UnsupportedFormat { path: PathBuf, extension: String },
    #[error("mesh file {} is not valid {format}: {message}", path.display())]
    Parse {
        path: PathBuf,
        format: &'static str,
        message: String,
    },
    #[error("mesh file {} contains no triangles", path.display())]
    Empty { path: PathBuf },
}

/// Reads an STL or OBJ file (by extension) and multiplies every vertex
/// componentwise by `scale` (URDF's `<mesh scale="sx sy sz">`).
pub fn read_mesh(path: &Path, scale: Vec3) -> Result<TriangleMesh, MeshError> {
    let extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mut mesh = match extension.as_str() {
        "stl" => read_stl(path)?,
        "obj" => read_obj(path)?,
        _ => {
            return Err(MeshError::UnsupportedFormat {
                path: path.to_path_buf(),
                extension,
            });
        }
    };
    if mesh.indices.is_empty() {
        return Err(MeshError::Empty {
            path: path.to_path_buf(),
        });
    }
    for v in &mut mesh.vertices {
        v.coords.component_mul_assign(&scale);
    }
    Ok(mesh)
}

fn open(path: &Path) -> Result<std::fs::File, MeshError> {
    std::fs::File::open(path).map_err(|source| MeshError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads an ASCII or binary STL file.
pub fn read_stl(path: &Path) -> Result<TriangleMesh, MeshError> {
    let mut file = BufReader::new(open(path)?);
    let parse_error = |message: String| MeshError::Parse {
        path: path.to_path_buf(),
        format: "STL",
        message,
    };
    let stl = stl_io::read_stl(&mut file).map_err(|e| parse_error(e.to_string()))?;
    let vertices = stl
        .vertices
        .iter()
        .map(|v| Pt3::new(v.0[0] as f64, v.0[1] as f64, v.0[2] as f64))
        .collect::<Vec<_>>();
    let mut indices = Vec::with_capacity(stl.faces.len());
    for face in &stl.faces {
        let mut tri = [0u32; 3];
        for (slot, &i) in tri.iter_mut().zip(face.vertices.iter()) {
            // stl_io builds its indices itself, but a file with more than
            // u32::MAX vertices cannot be represented in `Shape::TriMesh`.
            *slot = u32::try_from(i)
                .ok()
                .filter(|&i| (i as usize) < vertices.len())
                .ok_or_else(|| parse_error(format!("vertex index {i} out of range")))?;
        }
        indices.push(tri);
    }
    let objects = std::iter::once(0..vertices.len()).collect();
    Ok(TriangleMesh {
        vertices,
        indices,
        objects,
    })
}

/// Reads a Wavefront OBJ file, merging all its objects into one mesh.
pub fn read_obj(path: &Path) -> Result<TriangleMesh, MeshError> {
    let mut file = BufReader::new(open(path)?);
    let options = tobj::LoadOptions {
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    // Materials are not needed for geometry: never open .mtl files.
    let (models, _materials) = tobj::load_obj_buf(&mut file, &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| MeshError::Parse {
        path: path.to_path_buf(),
        format: "OBJ",
        message: e.to_string(),
    })?;
    let mut mesh = TriangleMesh {
        vertices: Vec::new(),
        indices: Vec::new(),
        objects: Vec::new(),
    };
    for model in &models {
        let m = &model.mesh;
        let base = mesh.vertices.len();
        let count = m.positions.len() / 3;
        mesh.vertices.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Pt3::new(p[0] as f64, p[1] as f64, p[2] as f64)),
        );
        for tri in m.indices.chunks_exact(3) {
            let mut out = [0u32; 3];
            for (slot, &i) in out.iter_mut().zip(tri) {
                if i as usize >= count {
                    return Err(MeshError::Parse {
                        path: path.to_path_buf(),
                        format: "OBJ",
                        message: format!("face refers to vertex {} of {count}", i as usize + 1),
                    });
                }
                *slot = u32::try_from(base + i as usize).map_err(|_| MeshError::Parse {
                    path: path.to_path_buf(),
                    format: "OBJ",
                    message: "more than 2^32 vertices".to_string(),
                })?;
            }
            mesh.indices.push(out);
        }
        if count > 0 {
            mesh.objects.push(base..base + count);
        }
    }
    Ok(mesh)
}
