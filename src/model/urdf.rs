//! The URDF's links and joints, read and checked: every link's inertia and collision
//! shapes, every joint's type, axis and limits, and the joints in tree order from the root.

use super::*;

/// The URDF's links, in file order, and their index by name.
pub(super) fn links<'r>(
    up: &Path,
    robot: &'r urdf_rs::Robot,
) -> Result<(Vec<Link>, HashMap<&'r str, LinkId>)> {
    if robot.links.len() > MAX_LINKS {
        return Err(BadInput::new(
            up,
            "<robot>",
            format!("{} links, at most {MAX_LINKS} allowed", robot.links.len()),
        )
        .into());
    }
    let size = |key: &str, v: f64| limits::check(up, key, v, limits::SHAPE_SIZE);
    let mut shapes = 0usize;
    let mut index: HashMap<&str, LinkId> = HashMap::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for (i, l) in robot.links.iter().enumerate() {
        let loc = format!("link '{}'", l.name);
        if l.name.is_empty() {
            return Err(BadInput::new(up, format!("link #{i}"), "has no name").into());
        }
        if index.insert(l.name.as_str(), i).is_some() {
            return Err(BadInput::new(up, loc, "is defined twice").into());
        }
        let m = l.inertial.mass.value;
        limits::check(up, &format!("{loc} <inertial><mass>"), m, limits::LINK_MASS)?;
        let it = &l.inertial.inertia;
        let local = Matrix3::new(
            it.ixx, it.ixy, it.ixz, it.ixy, it.iyy, it.iyz, it.ixz, it.iyz, it.izz,
        );
        for (k, v) in [("ixx", it.ixx), ("iyy", it.iyy), ("izz", it.izz)] {
            limits::check(
                up,
                &format!("{loc} <inertial><inertia {k}>"),
                v,
                limits::INERTIA,
            )?;
        }
        // An off-diagonal entry is bounded by the diagonal for a physical inertia (the
        // positive-definite check below); here only as large as a diagonal entry may be.
        for (k, v) in [("ixy", it.ixy), ("ixz", it.ixz), ("iyz", it.iyz)] {
            let hi = limits::INERTIA.hi;
            limits::check(
                up,
                &format!("{loc} <inertial><inertia {k}>"),
                v,
                limits::Bound { lo: -hi, hi },
            )?;
        }
        let io = pose_of(&l.inertial.origin);
        limits::origin(
            up,
            &format!("{loc} <inertial><origin>"),
            &l.inertial.origin.xyz.0,
            &l.inertial.origin.rpy.0,
        )?;
        let r = io.rotation.to_rotation_matrix();
        let inertia = r.matrix() * local * r.matrix().transpose();
        if inertia.symmetric_eigenvalues().iter().any(|&e| e <= 0.0) {
            return Err(BadInput::new(
                up,
                format!("{loc} <inertial><inertia>"),
                "is not positive definite",
            )
            .into());
        }
        if l.collision.len() > MAX_SHAPES_PER_LINK {
            return Err(BadInput::new(
                up,
                format!("{loc} <collision>"),
                format!(
                    "{} collision shapes, at most {MAX_SHAPES_PER_LINK} per link allowed",
                    l.collision.len()
                ),
            )
            .into());
        }
        shapes += l.collision.len();
        if shapes > MAX_SHAPES {
            return Err(BadInput::new(
                up,
                format!("{loc} <collision>"),
                format!("the links up to this one have {shapes} collision shapes, at most {MAX_SHAPES} in all allowed"),
            )
            .into());
        }
        let mut collision = Vec::new();
        for (ci, c) in l.collision.iter().enumerate() {
            let cloc = format!("{loc} <collision> #{ci}");
            let kind = match &c.geometry {
                urdf_rs::Geometry::Box { size } => {
                    let s = Vector3::from(size.0);
                    for (k, v) in s.iter().enumerate() {
                        let key = format!("{cloc} box size[{k}]");
                        limits::check(up, &key, *v, limits::SHAPE_SIZE)?;
                    }
                    ShapeKind::Box { half: s / 2.0 }
                }
                urdf_rs::Geometry::Cylinder { radius, length } => {
                    size(&format!("{cloc} cylinder radius"), *radius)?;
                    size(&format!("{cloc} cylinder length"), *length)?;
                    ShapeKind::Cylinder {
                        radius: *radius,
                        length: *length,
                    }
                }
                urdf_rs::Geometry::Capsule { radius, length } => {
                    size(&format!("{cloc} capsule radius"), *radius)?;
                    size(&format!("{cloc} capsule length"), *length)?;
                    ShapeKind::Capsule {
                        radius: *radius,
                        length: *length,
                    }
                }
                urdf_rs::Geometry::Sphere { radius } => {
                    size(&format!("{cloc} sphere radius"), *radius)?;
                    ShapeKind::Sphere { radius: *radius }
                }
                urdf_rs::Geometry::Mesh { .. } => return Err(BadInput::new(
                    up,
                    cloc,
                    "mesh collision shapes are not supported; use box, cylinder, sphere or capsule",
                )
                .into()),
            };
            limits::origin(
                up,
                &format!("{cloc} <origin>"),
                &c.origin.xyz.0,
                &c.origin.rpy.0,
            )?;
            let origin = pose_of(&c.origin);
            if origin
                .translation
                .vector
                .iter()
                .chain(origin.rotation.coords.iter())
                .any(|v| !v.is_finite())
            {
                return Err(BadInput::new(up, cloc, "origin is not finite").into());
            }
            collision.push(Shape { kind, origin });
        }
        links.push(Link {
            name: l.name.clone(),
            mass: m,
            com: io.translation.vector,
            inertia,
            collision,
            parent_joint: None,
        });
    }
    Ok((links, index))
}

/// The URDF's joints in tree order from the base link `base` (each link's `parent_joint`
/// set to that order), and the root link.
pub(super) fn joints(
    up: &Path,
    sp: &Path,
    base: &str,
    robot: &urdf_rs::Robot,
    index: &HashMap<&str, LinkId>,
    links: &mut [Link],
) -> Result<(Vec<Joint>, LinkId)> {
    // Joints: names, links, types, limits.
    struct RawJoint {
        name: String,
        parent: LinkId,
        child: LinkId,
        origin: Isometry3<f64>,
        axis: Unit<Vector3<f64>>,
        lower: f64,
        upper: f64,
        effort: f64,
        velocity: f64,
    }
    let mut raw = Vec::new();
    let mut jnames: HashMap<&str, ()> = HashMap::new();
    for j in &robot.joints {
        let loc = format!("joint '{}'", j.name);
        if jnames.insert(j.name.as_str(), ()).is_some() {
            return Err(BadInput::new(up, loc, "is defined twice").into());
        }
        if j.joint_type != urdf_rs::JointType::Revolute {
            return Err(BadInput::new(
                up,
                loc,
                format!(
                    "type {:?} is not supported: every joint of this robot is revolute",
                    j.joint_type
                ),
            )
            .into());
        }
        let parent = *index.get(j.parent.link.as_str()).ok_or_else(|| {
            BadInput::new(
                up,
                format!("{loc} <parent>"),
                format!("link '{}' does not exist", j.parent.link),
            )
        })?;
        let child = *index.get(j.child.link.as_str()).ok_or_else(|| {
            BadInput::new(
                up,
                format!("{loc} <child>"),
                format!("link '{}' does not exist", j.child.link),
            )
        })?;
        if parent == child {
            return Err(BadInput::new(up, loc, "parent and child are the same link").into());
        }
        let lim = &j.limit;
        limits::check(
            up,
            &format!("{loc} <limit lower>"),
            lim.lower,
            limits::JOINT_LIMIT,
        )?;
        limits::check(
            up,
            &format!("{loc} <limit upper>"),
            lim.upper,
            limits::JOINT_LIMIT,
        )?;
        if lim.lower >= lim.upper {
            return Err(BadInput::new(
                up,
                format!("{loc} <limit>"),
                format!("lower {} must be below upper {}", lim.lower, lim.upper),
            )
            .into());
        }
        limits::check(
            up,
            &format!("{loc} <limit effort>"),
            lim.effort,
            limits::TORQUE,
        )?;
        limits::check(
            up,
            &format!("{loc} <limit velocity>"),
            lim.velocity,
            limits::RATE,
        )?;
        // Scaled by its largest entry before it is normalised: the norm of (1e300, 1e300,
        // 0) overflows, and the unit axis it gives would be zero.
        let a = Vector3::from(j.axis.xyz.0);
        let largest = a.amax();
        let a = if largest.is_finite() && largest > 0.0 {
            a / largest
        } else {
            a
        };
        if a.iter().any(|v| !v.is_finite()) || a.norm() < 1e-9 {
            return Err(BadInput::new(
                up,
                format!("{loc} <axis>"),
                "must be a finite non-zero vector",
            )
            .into());
        }
        limits::origin(
            up,
            &format!("{loc} <origin>"),
            &j.origin.xyz.0,
            &j.origin.rpy.0,
        )?;
        let origin = pose_of(&j.origin);
        if origin
            .translation
            .vector
            .iter()
            .chain(origin.rotation.coords.iter())
            .any(|v| !v.is_finite())
        {
            return Err(BadInput::new(up, format!("{loc} <origin>"), "is not finite").into());
        }
        if links[child].parent_joint.is_some() {
            return Err(BadInput::new(
                up,
                format!("{loc} <child>"),
                format!(
                    "link '{}' already has a parent joint (a kinematic loop)",
                    j.child.link
                ),
            )
            .into());
        }
        links[child].parent_joint = Some(raw.len());
        raw.push(RawJoint {
            name: j.name.clone(),
            parent,
            child,
            origin,
            axis: Unit::new_normalize(a),
            lower: lim.lower,
            upper: lim.upper,
            effort: lim.effort,
            velocity: lim.velocity,
        });
    }
    let root = index.get(base).copied().ok_or_else(|| {
        BadInput::new(
            sp,
            "base_link",
            format!("link '{}' is not in the URDF", base),
        )
    })?;
    if links[root].parent_joint.is_some() {
        return Err(BadInput::new(
            up,
            format!("link '{}'", base),
            "is the base link but has a parent joint",
        )
        .into());
    }
    for l in links.iter() {
        if l.parent_joint.is_none() && l.name != base {
            return Err(BadInput::new(
                up,
                format!("link '{}'", l.name),
                "has no parent joint and is not the base link (the tree is not connected)",
            )
            .into());
        }
    }
    // Tree order from the root, keeping the URDF's own order where it already has every
    // parent before its children. That order is what repeated passes over the joints in
    // file order give (each pass takes every joint whose parent link is reached by then);
    // it is computed here in one walk of the tree: a joint's pass is its parent joint's,
    // or one more when the parent joint comes later in the file; joints sort by (pass,
    // file position). Linear in the joints but for the sort; anything never reached sits
    // on a loop.
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    for (ji, j) in raw.iter().enumerate() {
        children[j.parent].push(ji);
    }
    let mut pass: Vec<Option<usize>> = vec![None; raw.len()];
    let mut stack: Vec<(usize, Option<usize>)> =
        children[root].iter().map(|&j| (j, None)).collect();
    while let Some((ji, parent_joint)) = stack.pop() {
        if pass[ji].is_some() {
            continue;
        }
        let p = match parent_joint {
            None => 0,
            Some(pj) => pass[pj].unwrap_or(0) + usize::from(pj > ji),
        };
        pass[ji] = Some(p);
        stack.extend(children[raw[ji].child].iter().map(|&c| (c, Some(ji))));
    }
    let mut order: Vec<usize> = (0..raw.len()).filter(|&j| pass[j].is_some()).collect();
    order.sort_by_key(|&j| (pass[j], j));
    if order.len() != raw.len() {
        let lost = raw
            .iter()
            .zip(&pass)
            .find(|(_, p)| p.is_none())
            .map(|(j, _)| j.name.clone())
            .unwrap_or_default();
        return Err(BadInput::new(
            up,
            format!("joint '{lost}'"),
            "is not reachable from the base link (a kinematic loop)",
        )
        .into());
    }
    let remap: HashMap<usize, usize> = order
        .iter()
        .enumerate()
        .map(|(new, &old)| (old, new))
        .collect();
    for l in links.iter_mut() {
        l.parent_joint = l.parent_joint.map(|j| remap[&j]);
    }
    let joints: Vec<Joint> = order
        .iter()
        .map(|&o| {
            let r = &raw[o];
            Joint {
                name: r.name.clone(),
                parent: r.parent,
                child: r.child,
                origin: r.origin,
                axis: r.axis,
                lower: r.lower,
                upper: r.upper,
                effort: r.effort,
                velocity: r.velocity,
                drive: JointDrive::Ankle,
                limb: usize::MAX,
            }
        })
        .collect();
    Ok((joints, root))
}
