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
// Execution semantics (the paper's, "Learning Specializers"): every operator
// executes whatever θ it is given, as a simulator would. `apply` returns false
// ONLY when `move_to` fails (IK unreachable); a grasp at a pose that does not
// enclose the object closes on nothing and the lift goes on; a release leaves
// the object where physics puts it (upright on the table top under its centre,
// or on the floor). Whether the effects hold is MEASURED in the resulting state
// by the predicate losses below, which are defined in every state a plan can
// reach (nothing held, wrong object held, object fallen or elsewhere, object
// just released or not), zero exactly when the fluent holds and with a nonzero
// slope in θ wherever positive. The search still accepts a step only when its
// effect losses are 0.
//
// The paper's difficulties are all here:
// - grasps depend on geometry: cylinders only from the side (pitch ≈ 0, between
//   25% and 80% of their height), bowls and vases only from above on their lip
//   (pitch ≈ π/2, fingers radial across the wall);
// - poses must agree with each other: where the object lands depends on where
//   it was grasped (the place pose is the object's target pose composed with the
//   grasp offset), and the lift pose must follow the grasp pose;
// - placing the first objects at the front of the goal table (nearest the robot)
//   can block reaching the back: the hand-crafted place rules try a free spot in
//   the front, middle and back thirds in that order; learning must find which
//   order and which grasp side a task needs.
//
// Tasks: 6 training tasks and 3 evaluation tasks over the three object types
// (see `task(...)` at the bottom); each task is a distribution over initial
// arrangements of N objects on the start table.

domain("tabletop");

object_type("table");
object_type("object");
constant("start", "table");
constant("goal", "table");

// ---------------------------------------------------------------- the scene
// The scene is the domain's (docs/domains.md, "The scene"): the paper's two
// tables, START to the robot's right and GOAL to its left, centred 0.67 m
// from the base axis, tops 30 × 40 cm at z = 0 (level with the robot's base)
// and solid down to the floor. Each table's local +x points away from the
// robot, so local −x is its FRONT (nearest the robot) and +x its BACK.
// table(name, #{ x, y, z, yaw, half_x, half_y, height }): a solid box whose
// top is centred at (x, y, z); height (below the top) defaults to the floor.
const TABLE_R = 0.67;
const START_YAW = -PI() / 4.0;
const GOAL_YAW = PI() / 4.0;
table("start", #{ x: TABLE_R * cos(START_YAW), y: TABLE_R * sin(START_YAW), z: 0.0, yaw: START_YAW, half_x: 0.15, half_y: 0.2 });
table("goal", #{ x: TABLE_R * cos(GOAL_YAW), y: TABLE_R * sin(GOAL_YAW), z: 0.0, yaw: GOAL_YAW, half_x: 0.15, half_y: 0.2 });
// The goal table's front, middle and back thirds, which the hand-crafted
// place rules try in that order (`free_spot`); the viewer draws them.
region("goal_front", #{ table: "goal", x: [-0.15, -0.05], y: [-0.2, 0.2] });
region("goal_middle", #{ table: "goal", x: [-0.05, 0.05], y: [-0.2, 0.2] });
region("goal_back", #{ table: "goal", x: [0.05, 0.15], y: [-0.2, 0.2] });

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
infeasibility("Obstructs");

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
    // learned (the paper's form, see "learned specializers' output" below):
    // θ = frame + scale ⊙ tanh(network output), one kind-blind frame for all
    // three networks, randomly initialised
    learned: #{ count: 3, base: "frame_grasp", scale: [0.08, 0.08, 0.13, 3.1416, 0.95], init_scale: 1.0, bound: true, turn: ["x", "y", "yaw"] },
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
    learned: #{ count: 3, base: "frame_lift", scale: [0.04, 0.04, 0.075, 0.3, 0.3], init_scale: 1.0, bound: true },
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
    learned: #{ count: 3, base: "frame_above_goal", scale: [0.32, 0.32, 0.035, 3.1416, 0.3], init_scale: 1.0, bound: true },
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
    learned: #{ count: 1, base: "frame_lower", scale: [0.03, 0.03, 0.045, 0.2, 0.2], init_scale: 1.0, bound: true },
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
const GRASP_Z_MID = 0.125;    // legal grasp heights lie 0..0.25 m above the object's bottom (a tall vase's lip)
const PLACE_DROP_MID = 0.045; // place lowers the hand by 0.01..0.08 m
const PLACE_HOVER = 0.05;     // the hand-crafted moveToPlace hovers the object 5 cm above the table
const PLACE_HEIGHT = 0.007;   // place releases the object's bottom 7 mm above the table
const PLACE_SLACK = 0.005;    // the hand-crafted place spots keep 5 mm inside the edge margin and clearance

// ---------------------------------------------------------------- world changes
// apply(world, args, θ) -> false only if `move_to` fails (IK unreachable):
// every other θ is executed as a simulator would, and the effect losses judge
// the result. The engine motion-plans from the previous configuration to the
// new one natively.
fn apply_move(w, args, th) {
    w.move_to(th)
}

// Tabletop's grasp rules: cylinders from the side, bowls and vases from
// above on the lip, with these thresholds (the engine's helpers are pure
// queries; `loss_at_grasp` below is the smooth version of the same rules).
const SIDE_GRASP = #{ offset: 0.01, low: 0.25, high: 0.8, pitch: 0.1 };
const LIP_GRASP = #{ radial: 0.01, height: 0.015, pitch: 0.1, across: 0.1 };

fn grasp_legal(w, o) {
    if w.object_kind(o) == "cylinder" { w.side_grasp_legal(o, SIDE_GRASP) } else { w.lip_grasp_legal(o, LIP_GRASP) }
}

// Close the gripper: it takes ?o if the hand encloses it (`grasp_legal`, a
// pure query), else it closes on nothing; then lift to θ either way.
fn apply_grasp(w, args, th) {
    let o = args[0];
    if w.held() == "" && grasp_legal(w, o) { w.attach(o); }
    w.move_to(th)
}

// Lower to θ, then open the gripper: the engine's `release()` drops whatever
// is held where physics puts it (onto the table top under its centre,
// upright, or to the floor) and does nothing when the hand is empty.
fn apply_place(w, args, th) {
    if !w.move_to(th) { return false; }
    w.release();
    true
}

// Every violation v (m or rad) costs pen(v): zero when v <= 0, then linear
// in centimetres (centiradians): the same slope for a millimetre as for a
// decimetre. (A squared term, PENALTY_SQUARE > 0, makes errors of decimetres
// dominate: their gradients are hundreds of times those near the legal set,
// Adam's second moment remembers them for ~1/(1 - β2) = 1000 steps, and the
// steps that matter near the legal set shrink to nothing. Measured with
// plain Adam on one moveToGrasp θ of a bowl at one object, 300 steps: 7 of 20
// reach loss 0 with the squared term, 19 of 20 without; see docs/results.md.)
// While the learners score L_τ
// (`training()`), a constraint whose quantity has a slope in θ at its
// boundary (distances, heights, angles, the arm's clearance) is tightened by
// TRAINING_MARGIN, so learned θ land strictly inside what the search accepts.
// The margin is NOT applied (`pen0`) where the quantity is 0 with zero slope
// when satisfied (`reach_error`: 0 wherever IK reaches θ) nor to the resting
// check of an object the step did not touch (constant in θ): there a margin
// is a constant band with no gradient, which a correct plan could never
// bring to 0.
const PENALTY_SQUARE = 0.0;     // weight of the squared term (1.0: the earlier shape, an ablation)
const TRAINING_MARGIN = 0.002;  // m or rad
fn margin() { if training() { TRAINING_MARGIN } else { 0.0 } }
fn pen_m(v, m) {
    let h = hinge(v + m) * 100.0;
    h + PENALTY_SQUARE * h * h
}
fn pen(v) { pen_m(v, margin()) }
fn pen0(v) { pen_m(v, 0.0) }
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
        // (the margin on `across` is at most half its room: a wide cylinder
        // leaves the fingers 1 mm, and a full margin would forbid every grasp)
        pen_m(abs(across) - room, min(margin(), 0.5 * room)) + pen(abs(along) - 0.009)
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
        + pen0(s.reach_error(th)) + pen0(s.reach_error(back))
}

// θ moved `dist` back along its approach axis.
fn backed_off(th, dist) {
    let c = cos(th[4]);
    [th[0] - dist * cos(th[3]) * c, th[1] - dist * sin(th[3]) * c, th[2] + dist * sin(th[4]), th[3], th[4]]
}

// Distance (m) from the tool point at θ to the middle of ?o (wherever ?o is):
// the slope a loss gives when the hand does not have ?o at all.
fn away(th, s, o) {
    let p = s.object_pos(o);
    let c = p[2] + 0.5 * s.object_dims(o).height;
    sqrt(sq(th[0] - p[0]) + sq(th[1] - p[1]) + sq(th[2] - c) + 1e-12)
}

// After grasp: ?o is held, and the lift pose keeps the grasp orientation and
// position in x/y and raises the hand by LIFT_MIN..LIFT_MAX. If the gripper
// closed on nothing (or ?o is not the object held): 1 plus the distance of
// the lift θ's tool point from ?o, so the loss is positive with a slope.
fn loss_holding(th, s, args) {
    if s.held() != args[0] { return 1.0 + away(th, s, args[0]); }
    let g = s.grasp_pose(args[0]); // the ee pose θ at which ?o was grasped
    let dz = th[2] - g[2];
    pen((abs(th[0] - g[0]) - 0.01)) + pen((abs(th[1] - g[1]) - 0.01))
        + pen((LIFT_MIN - dz)) + pen((dz - LIFT_MAX))
        + pen((abs(angle_diff(th[3], g[3])) - 0.05)) + pen((abs(th[4] - g[4]) - 0.05))
        + pen(ARM_CLEARANCE - s.arm_clearance(th, "")) + pen0(s.reach_error(th))
}

// Above the goal table: the held object (θ composed with the grasp offset)
// hovers above the table, inside its edges, clear of placed objects. If ?o
// is not held: 1 plus the distance of the tool point at θ from ?o.
fn loss_at_place(th, s, args) {
    let o = args[0];
    if s.held() != o { return 1.0 + away(th, s, o); }
    let q = held_object_pos(s, o, th);
    let t = s.table("goal");
    let rad = s.object_radius(o);
    let h = q[2] - t.z;
    placement_loss(s, o, q, rad, t, margin()) + pen((PLACE_HOVER_MIN - h)) + pen((h - PLACE_HOVER_MAX))
        + pen(ARM_CLEARANCE - s.arm_clearance(th, "")) + pen0(s.reach_error(th))
}

// On the table: the object rests on it (bottom within 1.5 cm above the
// top), inside its edges, clear of other objects.
fn loss_on_table(th, s, args) {
    let o = args[0];
    let t = s.table(args[1]);
    let rad = s.object_radius(o);
    if s.held() != o && s.released() != o {
        // resting where it is (a goal check, or a step that did not release
        // ?o): on the top, inside, clear — constant in θ, so no margin; when
        // it fails, a small term with a slope in θ (the tool point's distance
        // from ?o) is added, so the loss is never a flat positive band, and an
        // object resting correctly still gives exactly 0
        let q = lift3(s.object_pos(o));
        let rest = placement_loss(s, o, q, rad, t, 0.0) + pen0(abs(q[2] - t.z - 0.0075) - 0.0075);
        if rest > 0.0 { return rest + 0.1 * (1.0 + away(th, s, o)); }
        return rest;
    }
    // where the place θ puts the object, held or just released from θ (the
    // release drops it where physics puts it, but θ decided where and from
    // what height it was let go: a release off the table or from too high
    // is a failed placement with a slope toward a good one)
    let q = if s.held() == o { held_object_pos(s, o, th) } else { tool_point(th, s.released_offset()) };
    let g = if s.held() == o { s.grasp_pose(o) } else { s.released_grasp_pose() };
    let tilt = abs(th[4] - g[4]);
    let h = q[2] - t.z;
    // the bottom 2..12 mm above the top at release, its tilted rim clear of
    // it; the arm clear of everything but the object and in reach. (Not
    // here: that the next moveToGrasp can back off DEPART along the tool
    // axis. `reach_error` at the backed-off pose rejected departures that
    // succeed: hand-crafted 6/15 -> 3/15 solved on eval_cyl_mid.)
    placement_loss(s, o, q, rad, t, margin()) + pen(abs(h - 0.007) - 0.005) + pen(0.002 + rad * tilt - h)
        + pen(ARM_CLEARANCE - s.arm_clearance(th, o)) + pen0(s.reach_error(th))
}

// Inside the table's edges (in its own frame: local x radial, local y along
// the front edge) and clear of the objects already on it; `mg` is the
// training margin to apply (0 for the resting check).
fn placement_loss(s, o, q, rad, t, mg) {
    let m = EDGE_MARGIN + rad;
    let dx = q[0] - t.x;
    let dy = q[1] - t.y;
    let lx = t.c * dx + t.s * dy;
    let ly = t.c * dy - t.s * dx;
    let loss = pen_m(abs(lx) + m - t.hx, mg) + pen_m(abs(ly) + m - t.hy, mg);
    for other in s.objects_on(t.name) {
        if other != o {
            let p = s.object_pos(other);
            let need = rad + s.object_radius(other) + CLEARANCE;
            loss += pen_m(need - dist2(q[0] - p[0], q[1] - p[1]), mg);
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
// σ(state, args, step) -> θ. The fair baseline: task-agnostic rules a careful
// domain author writes in an afternoon, with genuinely distinct variants,
// tried in the order listed. They know the grasp rules and the tables, look
// at the objects already placed, and are not tuned against any task.
// moveToGrasp: three grasp sides — from the robot's side, and rotated about
// the object by 0.9 rad (52°) to the left and to the right (bowls and vases:
// the near, left and right points of the lip).
fn grasp_front(s, args, step) { grasp_from(s, args[0], 0.0) }
fn grasp_left(s, args, step) { grasp_from(s, args[0], 0.9) }
fn grasp_right(s, args, step) { grasp_from(s, args[0], -0.9) }

// Approach from the robot's side, rotated by `turn` radians about the object.
fn grasp_from(s, o, turn) {
    let p = s.object_pos(o);
    let d = s.object_dims(o);
    let b = s.base_position();
    let toward = wrap(atan2(p[1] - b[1], p[0] - b[0]) + turn); // direction from the robot to the object
    if s.object_kind(o) == "cylinder" {
        // side grasp at half height, approaching horizontally
        [p[0], p[1], p[2] + 0.5 * d.height, toward, 0.0]
    } else {
        // the near point of the lip, fingers radial
        let r = s.lip_radius(o);
        let a = toward + PI;
        [p[0] + r * cos(a), p[1] + r * sin(a), p[2] + s.lip_height(o), wrap(a + PI / 2.0), PI / 2.0]
    }
}

// grasp: close and lift straight up by 8, 12 or 18 cm (inside LIFT_MIN..LIFT_MAX).
fn lift_short(s, args, step) { lift_by(s, 0.08) }
fn lift_medium(s, args, step) { lift_by(s, 0.12) }
fn lift_high(s, args, step) { lift_by(s, 0.18) }
fn lift_by(s, dz) {
    let e = s.ee_theta();
    [e[0], e[1], e[2] + dz, e[3], e[4]]
}

// moveToPlace: a free spot in the FRONT, MIDDLE or BACK third of the goal
// table (local x, radial from the robot), the held object PLACE_HOVER above it.
fn above_goal_front(s, args, step) { above_goal_at(s, args[0], free_spot(s, args[0], 0)) }
fn above_goal_middle(s, args, step) { above_goal_at(s, args[0], free_spot(s, args[0], 1)) }
fn above_goal_back(s, args, step) { above_goal_at(s, args[0], free_spot(s, args[0], 2)) }

// The first spot of third `k` (0 front, 1 middle, 2 back) of the goal table,
// on a 1 cm grid searched from the third's centre line outward (sideways
// first), where an object of ?o's radius keeps EDGE_MARGIN + PLACE_SLACK from
// the edges and CLEARANCE + PLACE_SLACK from every object already on the
// table. If no spot of the third is free, the least crowded one (the largest
// worst gap to a neighbour).
fn free_spot(s, o, k) {
    let t = s.table("goal");
    let rad = s.object_radius(o);
    let m = EDGE_MARGIN + PLACE_SLACK + rad;
    let third = 2.0 * t.hx / 3.0;
    let x_lo = max(-t.hx + k.to_float() * third, -t.hx + m);
    let x_hi = min(-t.hx + (k + 1).to_float() * third, t.hx - m);
    if x_lo > x_hi {
        // the third is narrower than the object needs: its edge nearest the middle
        let x = if k == 0 { x_hi } else { x_lo };
        x_lo = x;
        x_hi = x;
    }
    let xc = 0.5 * (x_lo + x_hi);
    let nx = ((0.5 * (x_hi - x_lo)) / 0.01 + 1e-9).floor().to_int();
    let ny = ((t.hy - m) / 0.01 + 1e-9).floor().to_int();
    let placed = [];
    for other in s.objects_on("goal") { if other != o { placed.push(other); } }
    let best = s.table_point("goal", xc, 0.0);
    let best_gap = -1e9;
    for j in 0..(2 * ny + 1) {
        let ly = if j % 2 == 0 { (j / 2).to_float() * 0.01 } else { -((j + 1) / 2).to_float() * 0.01 };
        for i in 0..(2 * nx + 1) {
            let lx = xc + (if i % 2 == 0 { (i / 2).to_float() } else { -((i + 1) / 2).to_float() }) * 0.01;
            let p = s.table_point("goal", lx, ly);
            let gap = 1e9;
            for other in placed {
                let q = s.object_pos(other);
                let g = sqrt(sq(q[0] - p[0]) + sq(q[1] - p[1])) - (rad + s.object_radius(other) + CLEARANCE + PLACE_SLACK);
                if g < gap { gap = g; }
            }
            if gap >= 0.0 { return p; }
            if gap > best_gap { best_gap = gap; best = p; }
        }
    }
    best
}

// The hand above table point `p`, facing it from the robot, at the current
// pitch, the held object's bottom PLACE_HOVER above the table.
fn above_goal_at(s, o, p) {
    let t = s.table("goal");
    let b = s.base_position();
    hand_for_object_at(s, o, atan2(p[1] - b[1], p[0] - b[0]), s.ee_theta()[4], [p[0], p[1], t.z + PLACE_HOVER])
}

// place: lower straight down until the held object's bottom is PLACE_HEIGHT
// (7 mm) above the goal table. (Holding nothing: down by PLACE_HOVER.)
fn lower_onto_table(s, args, step) {
    let e = s.ee_theta();
    if s.held() != args[0] { return [e[0], e[1], e[2] - PLACE_HOVER, e[3], e[4]]; }
    let q = s.held_object_pos_now();
    let t = s.table("goal");
    [e[0], e[1], e[2] - (q[2] - t.z) + PLACE_HEIGHT, e[3], e[4]]
}

// The hand pose with the given yaw and pitch that puts the held object's
// bottom centre at `target` (the object hangs at the grasp offset). If ?o is
// not held (a grasp closed on nothing), the hand's own tool point goes 10 cm
// above `target`: any sensible pose, the plan's losses already say it failed.
fn hand_for_object_at(s, o, yaw, pitch, target) {
    if s.held() != o { return [target[0], target[1], target[2] + 0.1, yaw, pitch]; }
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
    hand_for_object_at(s, args[0], rng.uniform(-PI, PI), e[4], [p[0], p[1], t.z + rng.uniform(PLACE_HOVER_MIN, PLACE_HOVER_MAX)])
}

fn sample_lower(s, args, rng) { lower_onto_table(s, args, 0) }

// ---------------------------------------------------------------- learned specializers' output
// The paper's form: each network maps the features to θ normalised to a box,
// θ = frame(state, args, step) + scale ⊙ tanh(y) (`bound: true`; the engine
// then clamps θ to the operator's bounds). One kind-blind frame per operator,
// shared by all its networks; no hand-crafted rule is a base, and every frame
// uses only what the hand-crafted rules also know. Networks start at random
// (`init_scale: 1`, seeded per network), so siblings propose different θ from
// the first iteration. `scale` is the half-width of a box that holds every
// legal θ of the operator for every object kind:
// - moveToGrasp, `frame_grasp`: ?o's bottom centre, yaw from the robot's base
//   toward ?o, pitch π/4; ± [8 cm, 8 cm, 27 cm, π, 0.95]: side grasps of
//   cylinders (on the axis, 25–80 % of heights up to 26 cm, pitch 0) and lip
//   grasps of bowls and vases (radius ≤ 3.6 cm from the centre, at the lip up
//   to 24 cm high, pitch π/2, any yaw). `turn: ["x", "y", "yaw"]`: the x, y
//   offsets are in the hand's own frame (turned by the final yaw), so one
//   offset means the same grasp from every side: a lip grasp is the offset
//   (0, ±lip radius) whatever the yaw, where in world axes the network would
//   have to learn the rotation itself (an ablation in docs/results.md).
// - grasp, `frame_here`: the hand where it is; ± [4 cm, 4 cm, 25 cm, 0.3, 0.3]
//   (the lift raises 6–20 cm and keeps x, y within 1 cm).
// - moveToPlace, `frame_above_goal`: the hand that puts the held object's
//   bottom PLACE_HOVER above the goal table's centre, facing it from the
//   robot, at the current pitch; ± [32 cm, 32 cm, 6 cm, π, 0.3]: the whole
//   table top (its corners are 25 cm from the centre in x and y, plus a lip
//   grasp's offset swinging with the yaw), the 2–8 cm hover range, and any
//   yaw (measured: legal carry poses over the table, IK-reachable with
//   AtPlace 0, come within 0.1 rad of the opposite yaw).
// - place, `frame_here`: the hand where it is; ± [3 cm, 3 cm, 10 cm, 0.2, 0.2]
//   (lowering from a 2–8 cm hover to 2–12 mm above the table).
// The residual form (a network correcting one hand-crafted rule,
// `base: [rule, ...]` with `init_scale: 0`) is still accepted by the engine
// as an ablation; it is not this domain's default.
fn frame_grasp(s, args, step) {
    let p = s.object_pos(args[0]);
    let b = s.base_position();
    [p[0], p[1], p[2] + GRASP_Z_MID, atan2(p[1] - b[1], p[0] - b[0]), PI / 4.0]
}
fn frame_here(s, args, step) { s.ee_theta() }
// the hand raised by the middle of the lift range / lowered by the middle of
// the place drop (boxes of legal θ: both directions of z are never legal)
fn frame_lift(s, args, step) { let e = s.ee_theta(); [e[0], e[1], e[2] + 0.5 * (LIFT_MIN + LIFT_MAX), e[3], e[4]] }
fn frame_lower(s, args, step) { let e = s.ee_theta(); [e[0], e[1], e[2] - PLACE_DROP_MID, e[3], e[4]] }
fn frame_above_goal(s, args, step) {
    let t = s.table("goal");
    let b = s.base_position();
    hand_for_object_at(s, args[0], atan2(t.y - b[1], t.x - b[0]), s.ee_theta()[4], [t.x, t.y, t.z + PLACE_HOVER])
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
