// tabletop.rhai — the paper's domain (Chitnis et al. 2019, "Experiments").
//
// A KUKA iiwa moves every object from the START table to the GOAL table.
// Four operators, each with the object as its discrete argument and a target
// end-effector pose as its continuous parameters θ = [x, y, z, yaw, pitch]:
//   moveToGrasp(?o)  move the empty gripper to a grasp pose of ?o
//   grasp(?o)        close the gripper on ?o and lift it to θ
//   moveToPlace(?o)  carry ?o to a pose above the goal table
//   place(?o)        lower ?o to θ onto the goal table and release it
// Pose convention (native `pose_from_theta`): the tool's approach axis is
// (cos yaw cos pitch, sin yaw cos pitch, -sin pitch): pitch 0 approaches
// horizontally, pitch π/2 straight down; the fingers close horizontally,
// perpendicular to the approach's yaw.
//
// The paper's difficulties are all here:
// - grasps depend on geometry: cylinders only from the side (pitch ≈ 0, between
//   25% and 80% of their height), bowls and vases only from above on their lip
//   (pitch ≈ π/2, fingers radial across the wall);
// - poses must agree with each other: where the object lands depends on where
//   it was grasped (the place pose is the object's target pose composed with the
//   grasp offset), and the lift pose must follow the grasp pose;
// - placing the first objects at the front of the goal table (nearest the robot)
//   blocks reaching the back: the hand-crafted place specializers do exactly that.
//
// Tasks: 6 training tasks and 3 evaluation tasks over the three object types
// (see `task(...)` at the bottom); each task is a distribution over initial
// arrangements of N objects on the start table.

domain("tabletop");

object_type("table");
object_type("object");
constant("start", "table");
constant("goal", "table");

// ---------------------------------------------------------------- predicates
// predicate(name, [argument types], loss function or "") — the loss is
// L_p(θ, state, args) ≥ 0, zero exactly when the fluent holds.
predicate("OnTable", ["object", "table"], "loss_on_table");
predicate("HandEmpty", [], "");
predicate("Holding", ["object"], "loss_holding");
predicate("AtGrasp", ["object"], "loss_at_grasp");
predicate("AtPlace", ["object"], "loss_at_place");
// Infeasibility fluent (Srivastava et al.): added to the initial state when a
// motion failure is caused by ?b while manipulating ?o. Never a goal, no loss.
predicate("Obstructs", ["object", "object"], "");

// ---------------------------------------------------------------- operators
let pose_lower = [-0.2, -1.2, -0.1, -3.1416, -0.2];
let pose_upper = [1.2, 1.2, 0.8, 3.1416, 1.7708];

operator("moveToGrasp", #{
    args: ["?o: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["HandEmpty()", "OnTable(?o, start)", "forall ?b: object. not Obstructs(?b, ?o)"],
    add: ["AtGrasp(?o)"],
    del: ["forall ?x: object. AtGrasp(?x)"],   // the hand leaves any other grasp pose
    apply: "apply_move",
    motion: true,
    depart: 0.04,      // back off the object just placed before moving on
    approach: 0.05,    // come straight in along the approach axis
    specializers: ["grasp_front", "grasp_left", "grasp_right"],
    sampler: "sample_grasp",
    // learned: θ = base + scale ⊙ network output (three networks, as in the
    // paper); network i corrects the i-th hand-crafted rule (see "learned
    // specializers' output" below)
    learned: #{ count: 3, base: ["grasp_front", "grasp_left", "grasp_right"], scale: [0.06, 0.06, 0.12, 3.1416, 1.6], init_scale: 0.0, bound: true },
});

operator("grasp", #{
    args: ["?o: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["HandEmpty()", "AtGrasp(?o)", "OnTable(?o, start)"],
    add: ["Holding(?o)"],
    // lifting ?o removes the obstructions it caused
    del: ["HandEmpty()", "AtGrasp(?o)", "OnTable(?o, start)", "forall ?x: object. Obstructs(?o, ?x)"],
    apply: "apply_grasp",
    motion: true,
    specializers: ["lift_short", "lift_medium", "lift_high"],
    sampler: "sample_lift",
    learned: #{ count: 3, base: ["lift_short", "lift_medium", "lift_high"], scale: [0.03, 0.03, 0.2, 0.2, 0.2], init_scale: 0.0, bound: true },
});

operator("moveToPlace", #{
    args: ["?o: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["Holding(?o)"],
    add: ["AtPlace(?o)"],
    del: [],
    apply: "apply_move",
    motion: true,
    specializers: ["above_goal_front", "above_goal_middle", "above_goal_back"],
    sampler: "sample_above_goal",
    learned: #{ count: 3, base: ["next_slot_0", "next_slot_1", "next_slot_2"], scale: [0.2, 0.2, 0.1, 1.0, 0.3], init_scale: 0.0, bound: true },
});

operator("place", #{
    args: ["?o: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["Holding(?o)", "AtPlace(?o)"],
    add: ["OnTable(?o, goal)", "HandEmpty()"],
    del: ["Holding(?o)", "AtPlace(?o)"],
    apply: "apply_place",
    motion: true,
    specializers: ["lower_onto_table"],
    sampler: "sample_lower",
    learned: #{ count: 1, base: "base_lower", scale: [0.03, 0.03, 0.12, 0.2, 0.2], init_scale: 0.0, bound: true },
});

// ---------------------------------------------------------------- constants
const LIFT_MIN = 0.06;        // a lift must raise the object by 6..20 cm
const LIFT_MAX = 0.20;
const PLACE_HOVER_MIN = 0.02; // moveToPlace hovers the object 2..8 cm above the table
const PLACE_HOVER_MAX = 0.08;
const EDGE_MARGIN = 0.02;     // placed objects keep 2 cm from the table edge
const CLEARANCE = 0.02;       // and 2 cm from each other
const PI = 3.14159265358979;
const FINGER_GAP = 0.06;      // between the fingers' inner faces (the URDF's gripper)
const ARM_CLEARANCE = 0.008;  // the arm keeps 8 mm from everything at grasp, lift and place poses
const APPROACH = 0.05;        // moveToGrasp's straight approach (its `approach`)

// ---------------------------------------------------------------- world changes
// apply(world, args, θ) -> true if the step is kinematically possible. The
// engine motion-plans from the previous configuration to the new one natively.
fn apply_move(w, args, th) {
    w.move_to(th)
}

fn apply_grasp(w, args, th) {
    let o = args[0];
    if !w.grasp_legal(o) { return false; }
    w.attach(o);
    w.move_to(th)
}

fn apply_place(w, args, th) {
    if !w.move_to(th) { return false; }
    w.release()
}

// Every violation v (m or rad) costs pen(v): zero when v <= 0, then linear
// plus quadratic in centimetres (centiradians), so a millimetre still has a
// clear slope next to errors of decimetres (as a squared hinge in metres, a
// finger 2 mm into an object would cost 4e-6). While the learners score L_τ
// (`training()`), every constraint is tightened by TRAINING_MARGIN, so learned
// θ land strictly inside what the search accepts.
const TRAINING_MARGIN = 0.002;  // m or rad
fn pen(v) {
    let h = hinge(if training() { v + TRAINING_MARGIN } else { v }) * 100.0;
    h + h * h
}
// ---------------------------------------------------------------- predicate losses
// Written on dual numbers: th[i] carries dθ/dθ_i, so the engine gets exact
// gradients. `s` is the resulting world state (read-only, plain floats).

// Grasp legality as a smooth loss; zero only when `grasp_legal` holds, the
// fingers clear the object and the arm at that pose clears everything else.
fn loss_at_grasp(th, s, args) {
    let o = args[0];
    let p = s.object_pos(o);
    let d = s.object_dims(o);
    let legal = if s.object_kind(o) == "cylinder" {
        // side grasp: the axis between the fingers (they close along
        // (-sin yaw, cos yaw), their inner faces FINGER_GAP / 2 from the tool
        // point), centred along the approach, between 25% and 80% of the
        // height, horizontal approach
        let dx = p[0] - th[0];
        let dy = p[1] - th[1];
        let along = dx * cos(th[3]) + dy * sin(th[3]);
        let across = dy * cos(th[3]) - dx * sin(th[3]);
        let room = max(FINGER_GAP / 2.0 - d.radius - 0.001, 0.0005);
        let z = th[2] - p[2];
        pen(abs(across) - room) + pen(abs(along) - 0.009)
            + pen(0.25 * d.height - z) + pen(z - 0.8 * d.height)
            + pen(abs(th[4]) - 0.1)
    } else {
        // top grasp on the lip: grasp point on the rim circle, fingers radial
        let r = s.lip_radius(o);
        let off = dist2(th[0] - p[0], th[1] - p[1]);
        let z = th[2] - (p[2] + s.lip_height(o));
        let along = atan2(th[1] - p[1], th[0] - p[0]);
        // fingers close along (-sin yaw, cos yaw); radial means yaw = along ± π/2
        let mis = abs(cos(th[3] - along));
        pen(abs(off - r) - 0.01) + pen(abs(z) - 0.015) + pen(abs(th[4] - PI / 2.0) - 0.1)
            + pen(mis - 0.1)
    };
    // ... and where the straight approach starts (APPROACH back along the axis)
    let back = backed_off(th, APPROACH);
    legal + pen(ARM_CLEARANCE - s.arm_clearance(th, o)) + pen(ARM_CLEARANCE - s.arm_clearance(back, o))
        + pen(s.reach_error(th)) + pen(s.reach_error(back))
}

// θ moved `dist` back along its approach axis.
fn backed_off(th, dist) {
    let c = cos(th[4]);
    [th[0] - dist * cos(th[3]) * c, th[1] - dist * sin(th[3]) * c, th[2] + dist * sin(th[4]), th[3], th[4]]
}

// After grasp: the lift pose keeps the grasp orientation and position in x/y,
// and raises the hand by LIFT_MIN..LIFT_MAX.
fn loss_holding(th, s, args) {
    let g = s.grasp_pose(args[0]); // the ee pose θ at which ?o was grasped
    let dz = th[2] - g[2];
    pen((abs(th[0] - g[0]) - 0.01)) + pen((abs(th[1] - g[1]) - 0.01))
        + pen((LIFT_MIN - dz)) + pen((dz - LIFT_MAX))
        + pen((abs(angle_diff(th[3], g[3])) - 0.05)) + pen((abs(th[4] - g[4]) - 0.05))
        + pen(ARM_CLEARANCE - s.arm_clearance(th, "")) + pen(s.reach_error(th))
}

// Above the goal table: the held object (θ composed with the grasp offset)
// hovers above the table, inside its edges, clear of placed objects.
fn loss_at_place(th, s, args) {
    let o = args[0];
    let q = held_object_pos(s, o, th);
    let t = s.table("goal");
    let rad = s.object_radius(o);
    let h = q[2] - t.z;
    placement_loss(s, o, q, rad, t) + pen((PLACE_HOVER_MIN - h)) + pen((h - PLACE_HOVER_MAX))
        + pen(ARM_CLEARANCE - s.arm_clearance(th, "")) + pen(s.reach_error(th))
}

// On the goal table: the object rests on it (bottom within 1.5 cm above the
// top), inside its edges, clear of other objects.
fn loss_on_table(th, s, args) {
    let o = args[0];
    let t = s.table(args[1]);
    let rad = s.object_radius(o);
    if s.held() != o && s.released() != o {
        // resting where it is (a goal check): on the top, inside, clear
        let q = lift3(s.object_pos(o));
        return placement_loss(s, o, q, rad, t) + pen(abs(q[2] - t.z - 0.0075) - 0.0075);
    }
    // where the place θ puts the object, held or just released from θ (the
    // release settles it onto the table, but θ decides its height then)
    let q = if s.held() == o { held_object_pos(s, o, th) } else { tool_point(th, s.released_offset()) };
    let g = if s.held() == o { s.grasp_pose(o) } else { s.released_grasp_pose() };
    let tilt = abs(th[4] - g[4]);
    let h = q[2] - t.z;
    // the bottom 2..12 mm above the top at release, its tilted rim clear of
    // it; the arm clear of everything but the object and in reach. (Not
    // here: that the next moveToGrasp can back off DEPART along the tool
    // axis. `reach_error` at the backed-off pose rejected departures that
    // succeed: hand-crafted 6/15 -> 3/15 solved on eval_cyl_mid.)
    placement_loss(s, o, q, rad, t) + pen(abs(h - 0.007) - 0.005) + pen(0.002 + rad * tilt - h)
        + pen(ARM_CLEARANCE - s.arm_clearance(th, o)) + pen(s.reach_error(th))
}

// Inside the table's edges (in its own frame: local x radial, local y along
// the front edge) and clear of the objects already on it.
fn placement_loss(s, o, q, rad, t) {
    let m = EDGE_MARGIN + rad;
    let dx = q[0] - t.x;
    let dy = q[1] - t.y;
    let lx = t.c * dx + t.s * dy;
    let ly = t.c * dy - t.s * dx;
    let loss = pen((abs(lx) + m - t.hx)) + pen((abs(ly) + m - t.hy));
    for other in s.objects_on(t.name) {
        if other != o {
            let p = s.object_pos(other);
            let need = rad + s.object_radius(other) + CLEARANCE;
            loss += pen((need - dist2(q[0] - p[0], q[1] - p[1])));
        }
    }
    loss
}

// Position of the held object's bottom centre if the hand were at pose θ.
fn held_object_pos(s, o, th) {
    tool_point(th, s.held_offset())
}

fn sq(x) { x * x }
fn dist2(dx, dy) { sqrt(dx * dx + dy * dy + 1e-12) }
fn lift3(p) { [dual(p[0]), dual(p[1]), dual(p[2])] }
fn angle_diff(a, b) { atan2(sin(a - b), cos(a - b)) }
fn wrap(a) { atan2(sin(a), cos(a)) }   // an angle into [-π, π]

// ---------------------------------------------------------------- hand-crafted specializers
// σ(state, args, step) -> θ. Task-agnostic, as in the paper: they know the
// grasp rules but not the task's geometry or the arrangement.
fn grasp_front(s, args, step) { grasp_from(s, args[0], 0.0) }
fn grasp_left(s, args, step) { grasp_from(s, args[0], 0.9) }
fn grasp_right(s, args, step) { grasp_from(s, args[0], -0.9) }

// Approach from the robot's side, rotated by `turn` radians about the object.
fn grasp_from(s, o, turn) {
    let p = s.object_pos(o);
    let d = s.object_dims(o);
    let toward = wrap(atan2(p[1], p[0]) + turn); // direction from the robot to the object
    if s.object_kind(o) == "cylinder" {
        [p[0], p[1], p[2] + 0.5 * d.height, toward, 0.0]
    } else {
        // the near point of the lip, fingers radial
        let r = s.lip_radius(o);
        let a = toward + PI;
        [p[0] + r * cos(a), p[1] + r * sin(a), p[2] + s.lip_height(o), wrap(a + PI / 2.0), PI / 2.0]
    }
}

fn lift_short(s, args, step) { lift_by(s, 0.08) }
fn lift_medium(s, args, step) { lift_by(s, 0.12) }
fn lift_high(s, args, step) { lift_by(s, 0.18) }
fn lift_by(s, dz) {
    let e = s.ee_theta();
    [e[0], e[1], e[2] + dz, e[3], e[4]]
}

fn above_goal_front(s, args, step) { above_goal_slot(s, args[0], s.objects_on("goal").len(), -1.0) }
fn above_goal_middle(s, args, step) { above_goal_slot(s, args[0], s.objects_on("goal").len(), 0.0) }
fn above_goal_back(s, args, step) { above_goal_slot(s, args[0], s.objects_on("goal").len(), 1.0) }

// A human's task-agnostic placing rule: fill the goal table in rows from the
// FRONT (nearest the robot) to the back, the k-th object into the k-th slot
// of the fixed grid below, shifted sideways by `shift` (in centimetres). It
// counts the objects placed but does not look where they are, does not know
// the objects' sizes, nor that the front rows block the way to the back:
// exactly the weakness of the paper's hand-crafted specializers.
fn above_goal_slot(s, o, k, shift) {
    let g = goal_grid(s);
    let row = (k / g.cols) % g.rows;
    let col = k % g.cols;
    above_goal_at(s, goal_slot_point(s, g, row, col, shift * 0.01))
}

// The goal table's slot grid: rows 9.4 cm apart from front to back (two
// objects of up to 3.6 cm radius with CLEARANCE between them), three columns
// spread over the width, EDGE_MARGIN inside the edges: 9 slots, room for the
// paper's 7 objects. (A denser 4-column grid leaves the fingers of a lip
// grasp no room between bowls: measured, the untrained learned set solved
// 11/30 vs 23/30 at 5 objects.)
fn goal_grid(s) {
    let t = s.table("goal");
    let m = EDGE_MARGIN + 0.036;
    let pitch = 0.094;
    #{ rows: ((2.0 * (t.hx - m)) / pitch + 1e-6).floor().to_int() + 1, cols: 3,
       x0: -t.hx + m, y0: -t.hy + m, dx: pitch, dy: t.hy - m }
}
// Slot (row, col) of grid `g` in world coordinates, moved `dy` sideways.
fn goal_slot_point(s, g, row, col, dy) { s.table_point("goal", g.x0 + row.to_float() * g.dx, g.y0 + col.to_float() * g.dy + dy) }

// The k-th FREE slot of the grid (no object on the goal table within
// CLEARANCE of an object of ?o's radius there), rows from the BACK: what the
// learned moveToPlace networks start from (see "learned specializers'
// output"). Falls back to the front corner when fewer than k + 1 are free.
fn goal_free_slot(s, o, k) {
    let g = goal_grid(s);
    let rad = s.object_radius(o);
    let placed = s.objects_on("goal");
    let found = 0;
    for i in 0..g.rows {
        for col in 0..g.cols {
            let p = goal_slot_point(s, g, g.rows - 1 - i, col, 0.0);
            let free = true;
            for other in placed {
                if other == o { continue; }
                let q = s.object_pos(other);
                if dist2(q[0] - p[0], q[1] - p[1]) < rad + s.object_radius(other) + CLEARANCE { free = false; break; }
            }
            if free {
                if found == k { return above_goal_at(s, p); }
                found += 1;
            }
        }
    }
    above_goal_at(s, goal_slot_point(s, g, 0, 0, 0.0))
}

// The hand above table point `p`, facing it from the robot (radially
// outward), the held object's bottom 5 cm above the table.
fn above_goal_at(s, p) {
    let t = s.table("goal");
    let e = s.ee_theta();
    hand_for_object_at(s, atan2(p[1], p[0]), e[4], [p[0], p[1], t.z + 0.05])
}

fn lower_onto_table(s, args, step) {
    let e = s.ee_theta();
    let q = s.held_object_pos_now();
    let t = s.table("goal");
    [e[0], e[1], e[2] - (q[2] - t.z) + 0.004, e[3], e[4]]
}

// The hand pose with the given yaw and pitch that puts the held object's
// bottom centre at `target` (the object hangs at the grasp offset).
fn hand_for_object_at(s, yaw, pitch, target) {
    let r = pose_point([0.0, 0.0, 0.0, yaw, pitch], s.held_offset());
    [target[0] - r[0], target[1] - r[1], target[2] - r[2], yaw, pitch]
}

// ---------------------------------------------------------------- random conditional samplers
// Sample only poses that satisfy the operators' kinematic constraints (the
// paper's conditional random sampler): legal grasps, lifts, poses above the table.
fn sample_grasp(s, args, rng) {
    let o = args[0];
    let p = s.object_pos(o);
    let d = s.object_dims(o);
    let yaw = rng.uniform(-PI, PI);
    if s.object_kind(o) == "cylinder" {
        [p[0], p[1], p[2] + rng.uniform(0.25, 0.8) * d.height, yaw, 0.0]
    } else {
        let r = s.lip_radius(o);
        [p[0] + r * cos(yaw), p[1] + r * sin(yaw), p[2] + s.lip_height(o), wrap(yaw + PI / 2.0), PI / 2.0]
    }
}

fn sample_lift(s, args, rng) { lift_by(s, rng.uniform(LIFT_MIN, LIFT_MAX)) }

fn sample_above_goal(s, args, rng) {
    let t = s.table("goal");
    let p = s.table_point("goal", rng.uniform(-t.hx, t.hx), rng.uniform(-t.hy, t.hy));
    let e = s.ee_theta();
    hand_for_object_at(s, rng.uniform(-PI, PI), e[4], [p[0], p[1], t.z + rng.uniform(PLACE_HOVER_MIN, PLACE_HOVER_MAX)])
}

fn sample_lower(s, args, rng) { lower_onto_table(s, args, 0) }

// ---------------------------------------------------------------- learned specializers' output
// θ = base(state, args, step) + scale ⊙ y. Each network learns a correction
// (zero at first: `init_scale: 0`) to one of the task-agnostic rules above, so
// an untrained set proposes what the hand-crafted specializers do and
// learning starts from a set that solves some problems (PlanT then has plans to
// score). What the rules do not know (which side of a crowded object is free,
// which lift the carry needs, where on the goal table the next object fits
// and stays reachable) is what the networks learn. moveToPlace's networks
// start at the first three FREE slots counted from the back of the table
// (`goal_free_slot`), where the hand-crafted rule fills slots by count from
// the front and its three variants differ by a centimetre. So the place
// ORDER is in the parametrisation, not learned: L_τ has no term for a later
// step being blocked (PlanT scores only plans whose motions exist), so no
// learner of the paper's family is told that front-first placing blocks the
// back. The untrained set (the "iteration 0" rows) shows what this base is
// worth on its own. place starts 7 mm above the table. The domain's earlier
// parametrisation, around one kind-blind reference per operator, is kept as
// `base_grasp` / `base_lift` / `base_above_goal` (measured at 3 objects: no
// learned solve after 8000 MetaLearn iterations; docs/results.md).
fn next_slot_0(s, args, step) { goal_free_slot(s, args[0], 0) }
fn next_slot_1(s, args, step) { goal_free_slot(s, args[0], 1) }
fn next_slot_2(s, args, step) { goal_free_slot(s, args[0], 2) }
fn base_grasp(s, args, step) {
    let p = s.object_pos(args[0]);
    [p[0], p[1], p[2] + 0.5 * s.object_dims(args[0]).height, atan2(p[1], p[0]), 0.0]
}
fn base_here(s, args, step) { s.ee_theta() }
// straight up by the middle of the lift range
fn base_lift(s, args, step) { let e = s.ee_theta(); [e[0], e[1], e[2] + 0.5 * (LIFT_MIN + LIFT_MAX), e[3], e[4]] }
// straight down until the held object's bottom is 7 mm above the goal table
fn base_lower(s, args, step) {
    let e = s.ee_theta();
    let q = s.held_object_pos_now();
    [e[0], e[1], e[2] - (q[2] - s.table("goal").z) + 0.007, e[3], e[4]]
}
fn base_above_goal(s, args, step) {
    let t = s.table("goal");
    let e = s.ee_theta();
    [t.x, t.y, t.z + 0.15, atan2(t.y, t.x), e[4]]
}

// ---------------------------------------------------------------- learned specializers' input
// features(state, args, step) -> array of floats (the paper: end-effector
// pose, each object's position and geometry, robot base position, id of the
// held object), plus the operator's object argument.
fn features(s, args, step) {
    let f = s.ee_theta();
    f += s.base_position();
    f += s.object_features(args[0]);      // the argument object first
    for o in s.objects() { f += s.object_features(o); }
    f += [s.held_index() * 1.0];
    f += neighbour_sectors(s, args[0]);
    f += goal_occupancy(s);
    f
}

// How crowded each of 8 directions around ?o is (1: touching, 0: nothing
// within 15 cm), sector 0 facing the robot's base: what decides which side a
// hand can come from.
fn neighbour_sectors(s, o) {
    let p = s.object_pos(o);
    let b = s.base_position();
    let toward = atan2(b[1] - p[1], b[0] - p[0]);
    let occ = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    for other in s.objects() {
        if other == o || other == s.held() { continue; }
        let q = s.object_pos(other);
        if abs(q[2] - p[2]) > 0.05 { continue; }     // on another table
        let gap = sqrt((q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1])) - s.object_radius(o) - s.object_radius(other);
        if gap > 0.15 { continue; }
        let a = wrap(atan2(q[1] - p[1], q[0] - p[0]) - toward);
        let k = ((a + PI) / (PI / 4.0) + 0.5).floor().to_int() % 8;
        let v = 1.0 - max(gap, 0.0) / 0.15;
        if v > occ[k] { occ[k] = v; }
    }
    occ
}

// The goal table as a 3 x 4 grid (radial x sideways): 1 where a placed
// object's centre is within a cell's reach, 0 where the cell is free.
fn goal_occupancy(s) {
    let t = s.table("goal");
    let occ = [];
    for i in 0..3 {
        for j in 0..4 {
            let lx = -t.hx + (i.to_float() + 0.5) * (2.0 * t.hx / 3.0);
            let ly = -t.hy + (j.to_float() + 0.5) * (2.0 * t.hy / 4.0);
            let c = s.table_point("goal", lx, ly);
            let v = 0.0;
            for o in s.objects_on("goal") {
                let q = s.object_pos(o);
                let d = sqrt((q[0] - c[0]) * (q[0] - c[0]) + (q[1] - c[1]) * (q[1] - c[1]));
                let w = max(0.0, 1.0 - d / 0.1);
                if w > v { v = w; }
            }
            occ.push(v);
        }
    }
    occ
}

// ---------------------------------------------------------------- tasks
// task(name, split, spec): spec maps each object kind the task uses to its
// size ranges (m); sizes are drawn per object, arrangements are random on the
// start table. Cylinders are taller than the arm's wrist is thick (a side
// grasp lower than ~9 cm puts the wrist into the table); bowls and vases are
// grasped on their lip, so any height works.
task("train_cyl_thin",   "train", #{ cylinder: #{ radius: [0.018, 0.022], height: [0.20, 0.26] } });
task("train_cyl_wide",   "train", #{ cylinder: #{ radius: [0.024, 0.028], height: [0.16, 0.20] } });
task("train_bowl_small", "train", #{ bowl: #{ radius: [0.030, 0.033], height: [0.04, 0.06] } });
task("train_vase_tall",  "train", #{ vase: #{ radius: [0.030, 0.034], height: [0.18, 0.24] } });
task("train_mix_cb",     "train", #{ cylinder: #{ radius: [0.020, 0.026], height: [0.16, 0.22] },
                                     bowl: #{ radius: [0.030, 0.034], height: [0.04, 0.06] } });
task("train_mix_bv",     "train", #{ bowl: #{ radius: [0.032, 0.036], height: [0.05, 0.07] },
                                     vase: #{ radius: [0.030, 0.034], height: [0.14, 0.18] } });
task("eval_cyl_mid",     "eval",  #{ cylinder: #{ radius: [0.021, 0.027], height: [0.17, 0.24] } });
task("eval_bowl_large",  "eval",  #{ bowl: #{ radius: [0.033, 0.036], height: [0.05, 0.07] } });
task("eval_mix_all",     "eval",  #{ cylinder: #{ radius: [0.022, 0.026], height: [0.18, 0.22] },
                                     bowl: #{ radius: [0.031, 0.035], height: [0.04, 0.06] },
                                     vase: #{ radius: [0.031, 0.035], height: [0.16, 0.20] } });

// initial_state(task spec, number of objects, rng, state) -> array of objects
// #{ name, kind, radius, height, x, y } on the start table: a jittered grid
// (cells chosen at random, each object jittered within its cell), so any
// count that fits the table arranges without overlaps.
fn initial_state(spec, n, rng, s) {
    let t = s.table("start");
    let kinds = spec.keys();
    let rmax = 0.0;
    for k in kinds { if spec[k].radius[1] > rmax { rmax = spec[k].radius[1]; } }
    let pitch = 2.0 * rmax + 0.015;
    let nx = ((2.0 * t.hx - 0.02) / pitch).floor().to_int();
    let ny = ((2.0 * t.hy - 0.02) / pitch).floor().to_int();
    if nx * ny < n { throw "only " + (nx * ny) + " objects of this task fit on the start table, asked for " + n; }
    let cells = [];
    for c in 0..(nx * ny) { cells.push(c); }
    let objs = [];
    for i in 0..n {
        let kind = kinds[rng.index(kinds.len())];
        let k = spec[kind];
        let r = rng.uniform(k.radius[0], k.radius[1]);
        let h = rng.uniform(k.height[0], k.height[1]);
        let c = cells.remove(rng.index(cells.len()));
        let slack = pitch / 2.0 - r - 0.005;
        let lx = -(nx.to_float() * pitch) / 2.0 + (c % nx).to_float() * pitch + pitch / 2.0 + rng.uniform(-slack, slack);
        let ly = -(ny.to_float() * pitch) / 2.0 + (c / nx).to_float() * pitch + pitch / 2.0 + rng.uniform(-slack, slack);
        let p = s.table_point("start", lx, ly);
        objs.push(#{ name: kind + "_" + i, kind: kind, radius: r, height: h, x: p[0], y: p[1] });
    }
    objs
}

// Initial facts and goal: everything starts on the start table, hand empty;
// the goal is everything on the goal table.
fn initial_facts(objs) {
    let f = ["HandEmpty()"];
    for o in objs { f.push("OnTable(" + o.name + ", start)"); }
    f
}

fn goal_facts(objs) {
    let g = [];
    for o in objs { g.push("OnTable(" + o.name + ", goal)"); }
    g
}
