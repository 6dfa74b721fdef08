//! URDF → [`Robot`], with `urdf-rs` doing the XML. A loader at the edge.
//!
//! What it keeps: the serial chain from the (single) root link to the end link,
//! plus every link hanging off that chain through fixed joints only.
//!
//! Conventions and limitations:
//! - Joints on the chain: `revolute`, `continuous` (a revolute joint bounded
//!   to ±2π), `prismatic`, `fixed` (folded into the next offset). `floating`,
//!   `planar` and `spherical` on the chain are errors; actuated joints off the
//!   chain are ignored. `<mimic>`, `<dynamics>`, `<safety_controller>` and
//!   inertials are ignored.
//! - Geometry: `box`, `cylinder` (along Z), `sphere`, `capsule` (urdf-rs's
//!   extension; `length` is the segment between the cap centres) and `mesh`.
//!   **Capsule convention**: a `<collision>`/`<visual>` named `capsule` whose
//!   geometry is a `<cylinder>` is read as a capsule with that segment length
//!   and radius (standard tools see the cylinder, which lies inside it).
//! - Meshes (`.stl`, `.obj`): collision meshes become the **convex hull** of
//!   their (scaled) vertices, [`Shape::ConvexHull`]: concave parts are filled.
//!   With [`MeshCollision::HullPerObject`], an OBJ with several objects
//!   becomes a [`Shape::Compound`] of one hull per object (no automatic
//!   convex decomposition). Hulls are reduced to their own vertices at load
//!   time; a collision mesh without volume (flat, or fewer than 4 points) is
//!   an error naming the file, link and mesh.
//!   Visual meshes are kept as [`Shape::TriMesh`]. Paths are relative to the
//!   URDF's directory; `file://` paths are absolute; `package://NAME/REST` is
//!   looked up as `REST` relative to the URDF's directory, then its parent,
//!   then as `NAME/REST` relative to the parent (no ROS package search).
//! - Default end link: the leaf link with the most actuated joints above it;
//!   among equals, one without geometry (a tool frame) is preferred, then the
//!   one declared last. Name it explicitly with [`UrdfOptions::end_link`].

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Translation3, Unit, UnitQuaternion};

use super::{Attachment, Chain, Joint, JointKind, Robot, RobotError, RobotLink};
use crate::geometry::mesh::{self, TriangleMesh};
use crate::geometry::{Iso3, Shape, Vec3};

/// Options for building a [`Robot`] from URDF.
#[derive(Debug, Clone, Default)]
pub struct UrdfOptions {
    /// The link that ends the chain and carries the tool frame. `None`: the
    /// default rule in the module documentation.
    pub end_link: Option<String>,
    /// How collision meshes become convex collision shapes.
    pub mesh_collision: MeshCollision,
}

/// How a collision mesh becomes collision geometry (collision queries need
/// convex pieces).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum MeshCollision {
    /// One convex hull of the whole mesh: fast, fills concavities.
    #[default]
    ConvexHull,
    /// One convex hull per object of the file (OBJ `o`/`g` groups), as a
    /// [`Shape::Compound`] when there are several: for meshes whose author
    /// already decomposed them into convex parts. STL files have one object.
    HullPerObject,
}

/// Bound used for `continuous` joints (radians).
pub const CONTINUOUS_LIMIT: f64 = 2.0 * std::f64::consts::PI;

/// Deepest element nesting a URDF may have (a real one nests about 5 deep).
pub const MAX_XML_DEPTH: usize = 64;

/// Most elements a URDF may have (a 7-joint arm with meshes has about 200).
pub const MAX_XML_ELEMENTS: usize = 100_000;

/// Element nesting depth and count of an XML text, from its tags alone
/// (comments, processing instructions, CDATA and declarations skipped): an
/// error naming the line where a limit is passed.
fn check_xml_shape(xml: &str) -> Result<(), String> {
    let b = xml.as_bytes();
    let (mut depth, mut elements, mut line, mut i) = (0usize, 0usize, 1usize, 0usize);
    while i < b.len() {
        match b[i] {
            b'\n' => line += 1,
            b'<' => {
                let rest = &b[i..];
                let skip_to = |pat: &[u8]| rest.windows(pat.len()).position(|w| w == pat).map(|p| p + pat.len());
                let end = if rest.starts_with(b"<!--") {
                    skip_to(b"-->")
                } else if rest.starts_with(b"<![CDATA[") {
                    skip_to(b"]]>")
                } else if rest.starts_with(b"<?") {
                    skip_to(b"?>")
                } else {
                    skip_to(b">")
                };
                let Some(end) = end else { break }; // the parser reports it
                let tag = &rest[..end];
                line += tag.iter().filter(|&&c| c == b'\n').count();
                if tag.starts_with(b"</") {
                    depth = depth.saturating_sub(1);
                } else if !tag.starts_with(b"<!") && !tag.starts_with(b"<?") {
                    elements += 1;
                    if !tag.ends_with(b"/>") {
                        depth += 1;
                    }
                    if depth > MAX_XML_DEPTH {
                        return Err(format!("line {line}: elements are nested more than {MAX_XML_DEPTH} deep (a URDF nests about 5 deep)"));
                    }
                    if elements > MAX_XML_ELEMENTS {
                        return Err(format!("line {line}: more than {MAX_XML_ELEMENTS} elements (a URDF of an arm has a few hundred)"));
                    }
                }
                i += end;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    Ok(())
}

/// Which element a parser's "missing field `F`" is about: the first
/// `<joint>` or `<link>` (by name and line) with neither an `F` child nor an
/// `F` attribute. The XML reader names the field only.
fn missing_field_owner(xml: &str, message: &str) -> Option<String> {
    let field = message.split("missing field `").nth(1)?.split('`').next()?;
    for kind in ["joint", "link"] {
        let open = format!("<{kind}");
        let mut at = 0;
        while let Some(p) = xml[at..].find(&open).map(|p| p + at) {
            at = p + open.len();
            if !xml[at..].starts_with(|c: char| c.is_whitespace() || c == '>' || c == '/') {
                continue;
            }
            let head_end = xml[p..].find('>').map_or(xml.len(), |e| p + e + 1);
            let head = &xml[p..head_end];
            let body_end = if head.ends_with("/>") { head_end } else { xml[p..].find(&format!("</{kind}>")).map_or(xml.len(), |e| p + e) };
            let body = &xml[p..body_end];
            let has = body.contains(&format!("<{field}")) || body.contains(&format!(" {field}=")) || body.contains(&format!("\t{field}=")) || body.contains(&format!("\n{field}="));
            if !has {
                let name = head.split("name=").nth(1).and_then(|r| r.trim_start_matches(['"', '\'']).split(['"', '\'']).next()).unwrap_or("?");
                let line = xml[..p].matches('\n').count() + 1;
                return Some(format!("{kind} `{name}` (line {line}) has no `{field}`"));
            }
        }
    }
    None
}

/// Reads and loads a URDF file.
pub fn load_file(path: &Path, options: &UrdfOptions) -> Result<Robot, RobotError> {
    let xml = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let base_dir = path.parent().unwrap_or(Path::new("."));
    load_str(&xml, base_dir, &path.display().to_string(), options)
}

/// Loads a URDF document; `base_dir` resolves relative mesh paths and
/// `source_name` names the document in errors.
pub fn load_str(
    xml: &str,
    base_dir: &Path,
    source_name: &str,
    options: &UrdfOptions,
) -> Result<Robot, RobotError> {
    let file = source_name.to_string();
    // The XML reader recurses per element: a deeply nested document would
    // overflow the stack, and a huge one take minutes. Refuse both first.
    if let Err(message) = check_xml_shape(xml) {
        return Err(RobotError::Parse { file, message });
    }
    // urdf-rs's XML stack is not known to panic, but "any panic is a bug"
    // holds for our users: a panic inside the parser becomes a parse error.
    let parsed = std::panic::catch_unwind(|| urdf_rs::read_from_string(xml));
    let urdf = match parsed {
        Ok(Ok(robot)) => robot,
        Ok(Err(e)) => {
            let mut message = e.to_string().trim_start_matches("custom: ").to_string();
            if let Some(whose) = missing_field_owner(xml, &message) {
                message = format!("{whose}: {message}");
            }
            return Err(RobotError::Parse { file, message });
        }
        Err(_) => {
            return Err(RobotError::Parse {
                file,
                message: "the URDF parser failed on this document".to_string(),
            });
        }
    };
    Loader {
        file,
        base_dir: base_dir.to_path_buf(),
        urdf,
        mesh_collision: options.mesh_collision,
    }
    .build(options)
}

struct Loader {
    file: String,
    base_dir: PathBuf,
    urdf: urdf_rs::Robot,
    mesh_collision: MeshCollision,
}

fn pose_of(p: &urdf_rs::Pose) -> Iso3 {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Iso3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Loader {
    fn build(self, options: &UrdfOptions) -> Result<Robot, RobotError> {
        let urdf = &self.urdf;
        let link_index: HashMap<&str, usize> = urdf
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.as_str(), i))
            .collect();
        // parent_joint[link] = index of the joint whose child it is.
        let mut parent_joint: Vec<Option<usize>> = vec![None; urdf.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); urdf.links.len()];
        for (ji, joint) in urdf.joints.iter().enumerate() {
            let lookup = |name: &str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| RobotError::UnknownLink {
                        file: self.file.clone(),
                        joint: joint.name.clone(),
                        link: name.to_string(),
                    })
            };
            let parent = lookup(&joint.parent.link)?;
            let child = lookup(&joint.child.link)?;
            if parent_joint[child].is_some() {
                return Err(self.invalid_joint(
                    &joint.name,
                    format!(
                        "link `{}` is the child of two joints (the URDF is not a tree)",
                        joint.child.link
                    ),
                ));
            }
            parent_joint[child] = Some(ji);
            children[parent].push(ji);
        }
        let roots: Vec<usize> = (0..urdf.links.len())
            .filter(|&l| parent_joint[l].is_none())
            .collect();
        if roots.len() != 1 {
            return Err(RobotError::Root {
                file: self.file.clone(),
                roots: roots.iter().map(|&l| urdf.links[l].name.clone()).collect(),
            });
        }
        let root = roots[0];

        let end = match &options.end_link {
            Some(name) => {
                *link_index
                    .get(name.as_str())
                    .ok_or_else(|| RobotError::UnknownEndLink {
                        file: self.file.clone(),
                        link: name.clone(),
                        available: urdf
                            .links
                            .iter()
                            .map(|l| l.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", "),
                    })?
            }
            None => self.default_end(root, &children),
        };

        // Walk up from the end link to the root; more steps than joints means a cycle.
        let mut chain_joints = Vec::new();
        let mut link = end;
        while link != root {
            let Some(ji) = parent_joint[link] else {
                return Err(self.no_chain(root, end));
            };
            chain_joints.push(ji);
            if chain_joints.len() > urdf.joints.len() {
                return Err(self.no_chain(root, end));
            }
            link = link_index[urdf.joints[ji].parent.link.as_str()];
        }
        chain_joints.reverse();

        // Walk down the chain: actuated joints start a new body; fixed joints
        // extend the current body's offset.
        let mut joints = Vec::new();
        let mut joint_names = Vec::new();
        let mut limits = Vec::new();
        let mut links = Vec::new();
        let mut offset = Iso3::identity();
        // The last chain link with geometry carries the tool (held objects).
        let mut carrier = self
            .attach_link(root, 0, offset, &mut links)?
            .then(|| urdf.links[root].name.clone());
        let on_chain: Vec<usize> = chain_joints.clone();
        for &ji in &chain_joints {
            let joint = &urdf.joints[ji];
            let origin = self.joint_origin(joint)?;
            let child = link_index[joint.child.link.as_str()];
            match joint.joint_type {
                urdf_rs::JointType::Fixed => {
                    offset *= origin;
                }
                urdf_rs::JointType::Revolute
                | urdf_rs::JointType::Continuous
                | urdf_rs::JointType::Prismatic => {
                    let (kind, lo, hi) = self.joint_limits(joint)?;
                    let axis = joint.axis.xyz.0;
                    let axis = Vec3::new(axis[0], axis[1], axis[2]);
                    if !axis.iter().all(|v| v.is_finite()) || axis.norm() < 1e-9 {
                        return Err(self
                            .invalid_joint(&joint.name, "the axis is zero or not finite".into()));
                    }
                    joints.push(Joint {
                        kind,
                        origin: offset * origin,
                        axis: Unit::new_normalize(axis),
                    });
                    joint_names.push(joint.name.clone());
                    let velocity = if joint.limit.velocity.is_finite() {
                        joint.limit.velocity
                    } else {
                        0.0
                    };
                    limits.push((lo, hi, velocity));
                    offset = Iso3::identity();
                }
                ref other => {
                    return Err(RobotError::UnsupportedJoint {
                        file: self.file.clone(),
                        joint: joint.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            }
            let body = joints.len();
            if self.attach_link(child, body, offset, &mut links)? {
                carrier = Some(urdf.links[child].name.clone());
            }
            // Links hanging off this chain link through fixed joints only.
            self.attach_fixed_subtree(
                child,
                body,
                offset,
                &children,
                &on_chain,
                &link_index,
                &mut links,
            )?;
        }
        // The root's own fixed subtree (e.g. a base plate).
        self.attach_fixed_subtree(
            root,
            0,
            Iso3::identity(),
            &children,
            &on_chain,
            &link_index,
            &mut links,
        )?;

        // Links below an actuated joint off the chain are not part of the
        // robot (a serial chain): say so when they have collision geometry,
        // since nothing will check them against the world.
        let dropped: Vec<&str> = urdf
            .links
            .iter()
            .filter(|l| !l.collision.is_empty() && !links.iter().any(|(kept, _)| kept.name == l.name))
            .map(|l| l.name.as_str())
            .collect();
        if !dropped.is_empty() {
            log::warn!(
                "{}: {} link(s) with collision geometry hang below actuated joints off the chain from `{}` to `{}` and are not part of the robot (they are never checked for collisions): {}",
                self.file,
                dropped.len(),
                urdf.links[root].name,
                urdf.links[end].name,
                dropped.join(", ")
            );
        }
        let tool = Attachment::new(joints.len(), offset);
        Ok(Robot::from_chain(Chain {
            name: urdf.name.clone(),
            joint_names,
            joints,
            limits,
            links,
            tool,
            tool_name: urdf.links[end].name.clone(),
            carrier,
        }))
    }

    fn default_end(&self, root: usize, children: &[Vec<usize>]) -> usize {
        // Depth-first from the root, counting actuated joints; iterative so a
        // deep URDF cannot overflow the stack.
        let urdf = &self.urdf;
        let index: HashMap<&str, usize> = urdf
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.as_str(), i))
            .collect();
        let mut best = (0usize, false, 0usize, root); // (actuated, no geometry, declaration order, link)
        let mut stack = vec![(root, 0usize)];
        let mut visited = vec![false; urdf.links.len()];
        while let Some((link, depth)) = stack.pop() {
            if std::mem::replace(&mut visited[link], true) {
                continue;
            }
            if children[link].is_empty() {
                let l = &urdf.links[link];
                let key = (
                    depth,
                    l.collision.is_empty() && l.visual.is_empty(),
                    link,
                    link,
                );
                if (key.0, key.1, key.2) > (best.0, best.1, best.2) {
                    best = key;
                }
            }
            for &ji in &children[link] {
                let j = &urdf.joints[ji];
                let actuated = !matches!(j.joint_type, urdf_rs::JointType::Fixed);
                stack.push((index[j.child.link.as_str()], depth + actuated as usize));
            }
        }
        best.3
    }

    #[allow(clippy::too_many_arguments)]
    fn attach_fixed_subtree(
        &self,
        link: usize,
        body: usize,
        offset: Iso3,
        children: &[Vec<usize>],
        on_chain: &[usize],
        index: &HashMap<&str, usize>,
        links: &mut Vec<(RobotLink, Attachment)>,
    ) -> Result<(), RobotError> {
        let mut stack = vec![(link, offset)];
        let mut steps = 0usize;
        while let Some((l, off)) = stack.pop() {
            steps += 1;
            if steps > self.urdf.links.len() {
                break; // a cycle; already rejected by the tree check above
            }
            for &ji in &children[l] {
                let joint = &self.urdf.joints[ji];
                if on_chain.contains(&ji) || joint.joint_type != urdf_rs::JointType::Fixed {
                    continue;
                }
                let child = index[joint.child.link.as_str()];
                let child_offset = off * self.joint_origin(joint)?;
                self.attach_link(child, body, child_offset, links)?;
                stack.push((child, child_offset));
            }
        }
        Ok(())
    }

    fn joint_origin(&self, joint: &urdf_rs::Joint) -> Result<Iso3, RobotError> {
        if !finite3(&joint.origin.xyz.0) || !finite3(&joint.origin.rpy.0) {
            return Err(self.invalid_joint(&joint.name, "the origin is not finite".into()));
        }
        Ok(pose_of(&joint.origin))
    }

    fn joint_limits(&self, joint: &urdf_rs::Joint) -> Result<(JointKind, f64, f64), RobotError> {
        let (lo, hi) = (joint.limit.lower, joint.limit.upper);
        let kind = match joint.joint_type {
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            _ => JointKind::Revolute,
        };
        if joint.joint_type == urdf_rs::JointType::Continuous {
            return Ok((kind, -CONTINUOUS_LIMIT, CONTINUOUS_LIMIT));
        }
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return Err(self.invalid_joint(
                &joint.name,
                format!("the limits are not an interval (lower {lo}, upper {hi})"),
            ));
        }
        if lo == hi {
            // urdf-rs reads an omitted `<limit>` as [0, 0]: a joint that
            // cannot move, which would silently freeze the arm there.
            return Err(self.invalid_joint(
                &joint.name,
                format!(
                    "its limits are [{lo}, {hi}], so it cannot move: a revolute or prismatic joint needs \
                     `<limit lower=\"…\" upper=\"…\" effort=\"…\" velocity=\"…\"/>` (URDF requires it; a joint \
                     without limits is `continuous`, one that never moves is `fixed`)"
                ),
            ));
        }
        if !lo.is_finite() || !hi.is_finite() {
            // URDF 1.2 allows omitted limits (infinite); sampling needs bounds.
            let bound = match kind {
                JointKind::Revolute => CONTINUOUS_LIMIT,
                JointKind::Prismatic => {
                    return Err(self.invalid_joint(
                        &joint.name,
                        "a prismatic joint needs finite limits".into(),
                    ));
                }
            };
            return Ok((kind, lo.max(-bound), hi.min(bound)));
        }
        Ok((kind, lo, hi))
    }

    fn attach_link(
        &self,
        link: usize,
        body: usize,
        offset: Iso3,
        links: &mut Vec<(RobotLink, Attachment)>,
    ) -> Result<bool, RobotError> {
        let l = &self.urdf.links[link];
        let mut collision = Vec::with_capacity(l.collision.len());
        for c in &l.collision {
            collision.push(self.shape(l, c.name.as_deref(), &c.origin, &c.geometry, true)?);
        }
        let mut visual = Vec::with_capacity(l.visual.len());
        for v in &l.visual {
            visual.push(self.shape(l, v.name.as_deref(), &v.origin, &v.geometry, false)?);
        }
        if collision.is_empty() && visual.is_empty() {
            return Ok(false);
        }
        links.push((
            RobotLink {
                name: l.name.clone(),
                collision,
                visual,
            },
            Attachment::new(body, offset),
        ));
        Ok(true)
    }

    fn shape(
        &self,
        link: &urdf_rs::Link,
        name: Option<&str>,
        origin: &urdf_rs::Pose,
        geometry: &urdf_rs::Geometry,
        for_collision: bool,
    ) -> Result<(Iso3, Shape), RobotError> {
        let bad = |reason: String| RobotError::InvalidGeometry {
            file: self.file.clone(),
            link: link.name.clone(),
            reason,
        };
        if !finite3(&origin.xyz.0) || !finite3(&origin.rpy.0) {
            return Err(bad("a geometry origin is not finite".into()));
        }
        let positive = |what: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(bad(format!("{what} must be positive and finite, got {v}")))
            }
        };
        let non_negative = |what: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(bad(format!(
                    "{what} must be non-negative and finite, got {v}"
                )))
            }
        };
        let shape = match geometry {
            urdf_rs::Geometry::Box { size } => {
                let [x, y, z] = size.0;
                Shape::Box {
                    half_extents: Vec3::new(
                        positive("box size x", x)? / 2.0,
                        positive("box size y", y)? / 2.0,
                        positive("box size z", z)? / 2.0,
                    ),
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length } => {
                let radius = positive("cylinder radius", *radius)?;
                if name == Some("capsule") {
                    Shape::Capsule {
                        radius,
                        half_length: non_negative("capsule length", *length)? / 2.0,
                    }
                } else {
                    Shape::Cylinder {
                        radius,
                        half_height: positive("cylinder length", *length)? / 2.0,
                    }
                }
            }
            urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule {
                radius: positive("capsule radius", *radius)?,
                half_length: non_negative("capsule length", *length)? / 2.0,
            },
            urdf_rs::Geometry::Sphere { radius } => Shape::Sphere {
                radius: positive("sphere radius", *radius)?,
            },
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let scale = scale.as_ref().map(|s| s.0).unwrap_or([1.0, 1.0, 1.0]);
                if !finite3(&scale) || scale.contains(&0.0) {
                    return Err(bad(format!(
                        "mesh scale {scale:?} must be finite and non-zero"
                    )));
                }
                let path = self.resolve_mesh(&link.name, filename)?;
                let mesh = mesh::read_mesh(&path, Vec3::new(scale[0], scale[1], scale[2]))
                    .map_err(|source| RobotError::Mesh {
                        file: self.file.clone(),
                        link: link.name.clone(),
                        mesh: path.clone(),
                        source: Box::new(source),
                    })?;
                let shape = mesh_shape(mesh, for_collision, self.mesh_collision);
                if for_collision {
                    reduce_hulls(shape).map_err(|reason| {
                        bad(format!(
                            "collision mesh {} cannot be made convex: {reason} (give it volume, or \
                             use a box for a flat part)",
                            path.display()
                        ))
                    })?
                } else {
                    shape
                }
            }
        };
        Ok((pose_of(origin), shape))
    }

    fn resolve_mesh(&self, link: &str, filename: &str) -> Result<PathBuf, RobotError> {
        let unresolvable = |reason: String| RobotError::MeshPath {
            file: self.file.clone(),
            link: link.to_string(),
            filename: filename.to_string(),
            reason,
        };
        if let Some(rest) = filename.strip_prefix("package://") {
            let (package, rel) = rest
                .split_once('/')
                .ok_or_else(|| unresolvable("expected package://PACKAGE/PATH".into()))?;
            let parent = self.base_dir.parent().unwrap_or(&self.base_dir);
            let candidates = [
                self.base_dir.join(rel),
                parent.join(rel),
                parent.join(package).join(rel),
            ];
            return candidates.iter().find(|c| c.is_file()).cloned().ok_or_else(|| {
                unresolvable(format!(
                    "ROS packages are not searched; looked for {} (place the mesh relative to the URDF, \
                     or use a relative path)",
                    candidates.iter().map(|c| c.display().to_string()).collect::<Vec<_>>().join(", ")
                ))
            });
        }
        if let Some(abs) = filename.strip_prefix("file://") {
            return Ok(PathBuf::from(abs));
        }
        if filename.contains("://") {
            return Err(unresolvable(
                "only relative paths, file:// and package:// are supported".into(),
            ));
        }
        Ok(self.base_dir.join(filename))
    }

    fn invalid_joint(&self, joint: &str, reason: String) -> RobotError {
        RobotError::InvalidJoint {
            file: self.file.clone(),
            joint: joint.to_string(),
            reason,
        }
    }

    fn no_chain(&self, root: usize, end: usize) -> RobotError {
        RobotError::NoChain {
            file: self.file.clone(),
            root: self.urdf.links[root].name.clone(),
            end: self.urdf.links[end].name.clone(),
        }
    }
}

/// Replaces each hull's points by the hull's own vertices (a 50k-vertex
/// mesh becomes a few hundred points), and finds a hull without volume now,
/// where the URDF file and link can be named, rather than when a scene is built.
/// A mesh as collision geometry, as links' collision meshes are: one convex
/// hull of the whole mesh, or one per object group of the file (`mode`),
/// each reduced to its hull's vertices; an error says why a piece cannot be
/// made convex.
pub fn mesh_collision_shape(mesh: TriangleMesh, mode: MeshCollision) -> Result<Shape, String> {
    reduce_hulls(mesh_shape(mesh, true, mode))
}

fn reduce_hulls(shape: Shape) -> Result<Shape, String> {
    let reduce = |points: &[crate::geometry::Pt3]| -> Result<Vec<crate::geometry::Pt3>, String> {
        let hull = crate::geometry::parry::convex_hull(points, "collision mesh")
            .map_err(|e| e.to_string())?;
        let polyhedron = hull
            .as_convex_polyhedron()
            .ok_or("the hull is not a polyhedron")?;
        Ok(polyhedron
            .points()
            .iter()
            .map(|v| crate::geometry::parry::from_vector(*v).into())
            .collect())
    };
    match shape {
        Shape::ConvexHull { points } => Ok(Shape::ConvexHull {
            points: reduce(&points)?,
        }),
        Shape::Compound { parts } => Ok(Shape::Compound {
            parts: parts
                .into_iter()
                .map(|(pose, part)| match part {
                    Shape::ConvexHull { points } => Ok((
                        pose,
                        Shape::ConvexHull {
                            points: reduce(&points)?,
                        },
                    )),
                    other => Ok((pose, other)),
                })
                .collect::<Result<_, String>>()?,
        }),
        other => Ok(other),
    }
}

/// A collision mesh becomes its convex hull (the points; parry builds the
/// hull when the scene is built), or one hull per object; a visual mesh stays
/// a triangle mesh.
fn mesh_shape(mesh: TriangleMesh, for_collision: bool, mode: MeshCollision) -> Shape {
    if for_collision {
        if mode == MeshCollision::HullPerObject && mesh.objects.len() > 1 {
            let parts = mesh
                .objects
                .iter()
                .map(|r| {
                    (
                        Iso3::identity(),
                        Shape::ConvexHull {
                            points: mesh.vertices[r.clone()].to_vec(),
                        },
                    )
                })
                .collect();
            return Shape::Compound { parts };
        }
        Shape::ConvexHull {
            points: mesh.vertices,
        }
    } else {
        Shape::TriMesh {
            vertices: mesh.vertices,
            indices: mesh.indices,
        }
    }
}
