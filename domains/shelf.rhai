// shelf.rhai — a second domain: from a bench onto a two-level shelf.
//
// The same KUKA iiwa and object kinds as tabletop.rhai, but the scene is the
// domain's: three fixed bodies declared below with `table(...)` — the bench
// the objects start on (to the robot's right) and a stepped shelf to its
// left, a LOW level at the front (top at z = 0, nearest the robot) and a
// HIGH level behind it (top at z = 0.25 m). Each object must go to the level
// its task names; `release()` settles an object onto the top under it, so
// an object let go over the high level rests at z = 0.25.
// Operators (θ = [x, y, z, yaw, pitch] as in tabletop.rhai):
//   moveToGrasp(?o)        move the empty gripper to a grasp pose of ?o
//   grasp(?o)              close the gripper on ?o and lift it to θ
//   moveToPlace(?o, ?l)    carry ?o to a pose above shelf level ?l
//   place(?o, ?l)          lower ?o onto level ?l and release it
//   moveToStack(?o, ?b)    carry ?o to a pose above the top of object ?b
//                          (resting on the low level, nothing on it yet)
//   stack(?o, ?b)          lower ?o onto ?b's top and release it
// What is hard here: the back of the high level is near the edge of the
// arm's reach (a top grasp of a bowl there is out of reach: the rules fall
// back to the middle third), objects already on a level crowd the next
// placement, and objects still on the bench block grasps (the search adds
// Obstructs facts for them, as in tabletop).
// The losses, specializers and samplers follow tabletop.rhai (copied and
// made to take the level as an argument); see that file for the reasoning.
// Stacking (the eval_stack / train_stack tasks): objects go to the low level
// in pairs, the second of each pair onto the first (`On(a, b)`); a task
// marks the objects that may carry another one with `Stackable(b)`, so the
// stacking operators never apply in the other tasks.

domain("shelf");

object_type("table");
object_type("level", "table");
object_type("object");
constant("bench", "table");
constant("shelf_low", "level");
constant("shelf_high", "level");

// ---------------------------------------------------------------- the scene
// table(name, #{ x, y, z, yaw, half_x, half_y, height }): a solid box whose
// top is centred at (x, y, z), its local +x turned by yaw (here: pointing
// away from the robot), half extents half_x, half_y; height (the thickness
// below the top) defaults to reaching the floor.
const BENCH_YAW = -0.785398163397448;   // -π/4: to the robot's right
const SHELF_YAW = 0.785398163397448;    //  π/4: to the robot's left
const LOW_R = 0.59;                     // radial distance of the low level's centre (m)
const HIGH_R = 0.77;                    // of the high level's centre
const LEVEL_HX = 0.09;                  // each level is 18 cm deep (radially)
const HIGH_Z = 0.25;                    // the high level's top (m)
table("bench", #{ x: 0.67 * cos(BENCH_YAW), y: 0.67 * sin(BENCH_YAW), z: 0.0, yaw: BENCH_YAW, half_x: 0.15, half_y: 0.2 });
table("shelf_low", #{ x: LOW_R * cos(SHELF_YAW), y: LOW_R * sin(SHELF_YAW), z: 0.0, yaw: SHELF_YAW, half_x: LEVEL_HX, half_y: 0.2 });
table("shelf_high", #{ x: HIGH_R * cos(SHELF_YAW), y: HIGH_R * sin(SHELF_YAW), z: HIGH_Z, yaw: SHELF_YAW, half_x: LEVEL_HX, half_y: 0.2 });

// ---------------------------------------------------------------- predicates
predicate("OnTable", ["object", "table"], "loss_on_table");
predicate("HandEmpty", [], "");
predicate("Holding", ["object"], "loss_holding");
predicate("AtGrasp", ["object"], "loss_at_grasp");
predicate("AtPlace", ["object", "level"], "loss_at_place");
// Stacking: ?a rests upright on ?b's top; the held ?a hovers above ?b's top;
// ?b may carry another object (given by the task's initial facts).
predicate("On", ["object", "object"], "loss_on");
predicate("AtStack", ["object", "object"], "loss_at_stack");
predicate("Stackable", ["object"], "");
// A base not yet placed (initial facts of a stacking task; `place` deletes
// it): towers are built only once every base stands on the level, since a
// tower is in the arm's way to the spots behind and beside it.
predicate("BaseWaiting", ["object"], "");
// Infeasibility fluent: added when a motion is blocked by ?b (an object still
// on the bench) while manipulating ?o.
predicate("Obstructs", ["object", "object"], "");
infeasibility("Obstructs");

// ---------------------------------------------------------------- operators
let pose_lower = [-0.2, -1.2, -0.1, -3.1416, -0.2];
let pose_upper = [1.2, 1.2, 0.8, 3.1416, 1.7708];

operator("moveToGrasp", #{
    args: ["?o: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["HandEmpty()", "OnTable(?o, bench)", "forall ?b: object. not Obstructs(?b, ?o)"],
    add: ["AtGrasp(?o)"],
    del: ["forall ?x: object. AtGrasp(?x)"],
    apply: "apply_move",
    motion: true,
    depart: 0.04,
    approach: 0.05,
    specializers: ["grasp_front", "grasp_left", "grasp_right"],
    sampler: "sample_grasp",
    learned: #{ count: 3, base: "frame_grasp", scale: [0.08, 0.08, 0.13, 3.1416, 0.95], init_scale: 1.0, bound: true, turn: ["x", "y", "yaw"] },
});

operator("grasp", #{
    args: ["?o: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["HandEmpty()", "AtGrasp(?o)", "OnTable(?o, bench)"],
    add: ["Holding(?o)"],
    del: ["HandEmpty()", "AtGrasp(?o)", "OnTable(?o, bench)", "forall ?x: object. Obstructs(?o, ?x)"],
    apply: "apply_grasp",
    motion: true,
    specializers: ["lift_short", "lift_medium", "lift_high"],
    sampler: "sample_lift",
    learned: #{ count: 3, base: "frame_lift", scale: [0.04, 0.04, 0.075, 0.3, 0.3], init_scale: 1.0, bound: true },
});

operator("moveToPlace", #{
    args: ["?o: object", "?l: level"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["Holding(?o)"],
    add: ["AtPlace(?o, ?l)"],
    del: ["forall ?x: level. AtPlace(?o, ?x)", "forall ?x: object. AtStack(?o, ?x)"],
    apply: "apply_move",
    motion: true,
    specializers: ["above_level_back", "above_level_middle", "above_level_front"],
    sampler: "sample_above_level",
    learned: #{ count: 3, base: "frame_above_level", scale: [0.32, 0.32, 0.035, 3.1416, 0.3], init_scale: 1.0, bound: true },
});

operator("place", #{
    args: ["?o: object", "?l: level"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["Holding(?o)", "AtPlace(?o, ?l)"],
    add: ["OnTable(?o, ?l)", "HandEmpty()"],
    del: ["Holding(?o)", "AtPlace(?o, ?l)", "BaseWaiting(?o)"],
    apply: "apply_place",
    motion: true,
    specializers: ["lower_onto_level"],
    sampler: "sample_lower",
    learned: #{ count: 1, base: "frame_lower", scale: [0.03, 0.03, 0.045, 0.2, 0.2], init_scale: 1.0, bound: true },
});

// Stacking on the low level: ?b must rest there with nothing on its top, be
// marked Stackable by the task, and the hand must hold ?o.
operator("moveToStack", #{
    args: ["?o: object", "?b: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["Holding(?o)", "Stackable(?b)", "OnTable(?b, shelf_low)", "forall ?x: object. not On(?x, ?b)", "forall ?x: object. not BaseWaiting(?x)"],
    add: ["AtStack(?o, ?b)"],
    del: ["forall ?x: object. AtStack(?o, ?x)", "forall ?x: level. AtPlace(?o, ?x)"],
    apply: "apply_move",
    motion: true,
    specializers: ["above_top_facing", "above_top_left", "above_top_right"],
    sampler: "sample_above_top",
    learned: #{ count: 3, base: "frame_above_top", scale: [0.06, 0.06, 0.035, 3.1416, 0.3], init_scale: 1.0, bound: true },
});

operator("stack", #{
    args: ["?o: object", "?b: object"],
    params: #{ names: ["x", "y", "z", "yaw", "pitch"], lower: pose_lower, upper: pose_upper },
    pre: ["Holding(?o)", "AtStack(?o, ?b)", "Stackable(?b)", "OnTable(?b, shelf_low)", "forall ?x: object. not On(?x, ?b)"],
    add: ["On(?o, ?b)", "HandEmpty()"],
    del: ["Holding(?o)", "AtStack(?o, ?b)"],
    apply: "apply_place",
    motion: true,
    specializers: ["lower_onto_top"],
    sampler: "sample_lower_onto_top",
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
const STACK_TOL = 0.01;       // a stacked object's centre is let go within 1 cm of the lower one's axis
const REST_TOL = 0.001;       // ... and rests on its top within 1 mm (the engine settles it exactly)

// ---------------------------------------------------------------- world changes
// apply(world, args, θ) -> false only if `move_to` fails (IK unreachable):
// every other θ is executed as a simulator would, and the effect losses judge
// the result. The engine motion-plans from the previous configuration to the
// new one natively.
fn apply_move(w, args, th) {
    w.move_to(th)
}

// Grasp rules (as tabletop's): cylinders from the side, bowls and vases from
// above on the lip, with these thresholds.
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

// Above level ?l: the held object (θ composed with the grasp offset)
// hovers above the table, inside its edges, clear of placed objects. If ?o
// is not held: 1 plus the distance of the tool point at θ from ?o.
fn loss_at_place(th, s, args) {
    let o = args[0];
    if s.held() != o { return 1.0 + away(th, s, o); }
    let q = held_object_pos(s, o, th);
    let t = s.table(args[1]);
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

// ---- stacking losses
// The top of object ?b: its bottom centre raised by its height (a bowl's
// open top counts as flat, as `release()` has it).
fn top_of(s, b) {
    let p = s.object_pos(b);
    [p[0], p[1], p[2] + s.object_dims(b).height]
}

// Above ?b: the held ?o (θ composed with the grasp offset) hovers
// PLACE_HOVER_MIN..PLACE_HOVER_MAX above ?b's top, its centre within
// STACK_TOL of ?b's axis; the arm clear and in reach. If ?o is not held:
// 1 plus the distance of the tool point at θ from ?o.
fn loss_at_stack(th, s, args) {
    let o = args[0];
    if s.held() != o { return 1.0 + away(th, s, o); }
    let q = held_object_pos(s, o, th);
    let t = top_of(s, args[1]);
    let h = q[2] - t[2];
    pen(dist2(q[0] - t[0], q[1] - t[1]) - STACK_TOL) + pen(PLACE_HOVER_MIN - h) + pen(h - PLACE_HOVER_MAX)
        + pen(ARM_CLEARANCE - s.arm_clearance(th, "")) + pen0(s.reach_error(th))
}

// ?a rests upright on ?b's top: its bottom at ?b's top height, its centre
// over ?b's top disc (what `release()` settles onto). Three cases, as in
// loss_on_table:
// - ?a neither held nor just released (a goal check, another step): the
//   resting check, constant in θ, so no margin; when it fails (or ?b is
//   held), 0.1 * (1 + the tool point's distance from ?a) is added, a slope.
// - ?a held or just released by this step: where the θ puts it (let go
//   2..12 mm above ?b's top, within STACK_TOL of its axis, its tilted rim
//   clear), the arm clear of everything but ?a and in reach; and, once
//   released, that physics did settle it on ?b's top (else 1 plus the slope
//   term).
fn loss_on(th, s, args) {
    let o = args[0];
    let b = args[1];
    if s.held() == b { return 1.0 + away(th, s, o); }
    let t = top_of(s, b);
    let rb = s.object_radius(b);
    if s.held() != o && s.released() != o {
        let q = lift3(s.object_pos(o));
        let rest = pen0(dist2(q[0] - t[0], q[1] - t[1]) - rb) + pen0(abs(q[2] - t[2]) - REST_TOL);
        if rest > 0.0 { return rest + 0.1 * (1.0 + away(th, s, o)); }
        return rest;
    }
    let q = if s.held() == o { held_object_pos(s, o, th) } else { tool_point(th, s.released_offset()) };
    let g = if s.held() == o { s.grasp_pose(o) } else { s.released_grasp_pose() };
    let tilt = abs(th[4] - g[4]);
    let h = q[2] - t[2];
    let loss = pen(dist2(q[0] - t[0], q[1] - t[1]) - STACK_TOL) + pen(abs(h - 0.007) - 0.005)
        + pen(0.002 + s.object_radius(o) * tilt - h)
        + pen(ARM_CLEARANCE - s.arm_clearance(th, o)) + pen0(s.reach_error(th));
    if s.held() != o {
        let r = s.object_pos(o);
        if dist2(r[0] - t[0], r[1] - t[1]) > rb || abs(r[2] - t[2]) > REST_TOL { loss += 1.0 + away(th, s, o); }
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
// tried in the order listed. They know the grasp rules and the levels, look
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

// moveToPlace: a free spot in the BACK, MIDDLE or FRONT third of level ?l
// (local x, radial from the robot), the held object PLACE_HOVER above it.
// Back first: on a shelf, an object at the front stands in the way of the
// next one (tabletop's rules try the front first).
fn above_level_back(s, args, step) { above_level_at(s, args[0], args[1], free_spot(s, args[0], args[1], 2)) }
fn above_level_middle(s, args, step) { above_level_at(s, args[0], args[1], free_spot(s, args[0], args[1], 1)) }
fn above_level_front(s, args, step) { above_level_at(s, args[0], args[1], free_spot(s, args[0], args[1], 0)) }

// The first spot of third `k` (0 front, 1 middle, 2 back) of level `l`,
// on a 1 cm grid searched from the third's centre line outward (sideways
// first), where an object of ?o's radius keeps EDGE_MARGIN + PLACE_SLACK from
// the edges and CLEARANCE + PLACE_SLACK from every object already on the
// table. If no spot of the third is free, the least crowded one (the largest
// worst gap to a neighbour).
fn free_spot(s, o, l, k) {
    let t = s.table(l);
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
    for other in s.objects_on(l) { if other != o { placed.push(other); } }
    let best = s.table_point(l, xc, 0.0);
    let best_gap = -1e9;
    for j in 0..(2 * ny + 1) {
        let ly = if j % 2 == 0 { (j / 2).to_float() * 0.01 } else { -((j + 1) / 2).to_float() * 0.01 };
        for i in 0..(2 * nx + 1) {
            let lx = xc + (if i % 2 == 0 { (i / 2).to_float() } else { -((i + 1) / 2).to_float() }) * 0.01;
            let p = s.table_point(l, lx, ly);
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
fn above_level_at(s, o, l, p) {
    let t = s.table(l);
    let b = s.base_position();
    hand_for_object_at(s, o, atan2(p[1] - b[1], p[0] - b[0]), s.ee_theta()[4], [p[0], p[1], t.z + PLACE_HOVER])
}

// place: lower straight down until the held object's bottom is PLACE_HEIGHT
// (7 mm) above level ?l. (Holding nothing: down by PLACE_HOVER.)
fn lower_onto_level(s, args, step) {
    let e = s.ee_theta();
    if s.held() != args[0] { return [e[0], e[1], e[2] - PLACE_HOVER, e[3], e[4]]; }
    let q = s.held_object_pos_now();
    let t = s.table(args[1]);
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

// moveToStack: the held object's centre over ?b's axis, its bottom
// PLACE_HOVER above ?b's top, at the current pitch; the hand facing ?b from
// the robot, or turned about ?b by 0.5 rad (29°) to the left or the right
// (an arm coming in beside a neighbouring stack or the high level's front).
fn above_top_facing(s, args, step) { above_top_at(s, args[0], args[1], 0.0) }
fn above_top_left(s, args, step) { above_top_at(s, args[0], args[1], 0.5) }
fn above_top_right(s, args, step) { above_top_at(s, args[0], args[1], -0.5) }
fn above_top_at(s, o, b, turn) {
    let t = top_of(s, b);
    let base = s.base_position();
    hand_for_object_at(s, o, wrap(atan2(t[1] - base[1], t[0] - base[0]) + turn), s.ee_theta()[4], [t[0], t[1], t[2] + PLACE_HOVER])
}

// stack: lower straight down until the held object's bottom is
// PLACE_HEIGHT (7 mm) above ?b's top. (Holding nothing: down by PLACE_HOVER.)
fn lower_onto_top(s, args, step) {
    let e = s.ee_theta();
    if s.held() != args[0] { return [e[0], e[1], e[2] - PLACE_HOVER, e[3], e[4]]; }
    let q = s.held_object_pos_now();
    let t = top_of(s, args[1]);
    [e[0], e[1], e[2] - (q[2] - t[2]) + PLACE_HEIGHT, e[3], e[4]]
}

// ---------------------------------------------------------------- random conditional samplers
// Sample only poses that satisfy the operators' kinematic constraints (the
// paper's conditional random sampler): legal grasps, lifts, poses above the level.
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

fn sample_above_level(s, args, rng) {
    let t = s.table(args[1]);
    let p = s.table_point(args[1], rng.uniform(-t.hx, t.hx), rng.uniform(-t.hy, t.hy));
    let e = s.ee_theta();
    hand_for_object_at(s, args[0], rng.uniform(-PI, PI), e[4], [p[0], p[1], t.z + rng.uniform(PLACE_HOVER_MIN, PLACE_HOVER_MAX)])
}

fn sample_lower(s, args, rng) { lower_onto_level(s, args, 0) }

// Above ?b: the held object's centre uniform in the disc of radius STACK_TOL
// about ?b's axis, 2..8 cm above its top, any yaw.
fn sample_above_top(s, args, rng) {
    let t = top_of(s, args[1]);
    let r = STACK_TOL * sqrt(rng.uniform(0.0, 1.0));
    let a = rng.uniform(-PI, PI);
    let e = s.ee_theta();
    hand_for_object_at(s, args[0], rng.uniform(-PI, PI), e[4], [t[0] + r * cos(a), t[1] + r * sin(a), t[2] + rng.uniform(PLACE_HOVER_MIN, PLACE_HOVER_MAX)])
}

fn sample_lower_onto_top(s, args, rng) { lower_onto_top(s, args, 0) }

// ---------------------------------------------------------------- learned specializers' output
// The paper's form, as in tabletop.rhai: θ = frame + scale ⊙ tanh(y), one
// kind-blind frame per operator. moveToPlace's box is tabletop's, ± 32 cm in
// world x and y around the level's centre: a level (18 x 40 cm, turned by
// π/4) spans ± 20.5 cm in each, plus a lip grasp's offset.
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
// moveToStack: the hand putting the held object's bottom PLACE_HOVER above
// ?b's top centre, facing it from the robot, at the current pitch (± 6 cm
// in x and y: the 1 cm disc plus a lip grasp's offset, turned by any yaw).
fn frame_above_top(s, args, step) { above_top_at(s, args[0], args[1], 0.0) }
fn frame_above_level(s, args, step) {
    let t = s.table(args[1]);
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
    f += occupancy(s, "shelf_low");
    f += occupancy(s, "shelf_high");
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
        if abs(q[2] - p[2]) > 0.05 { continue; }     // on another level
        let gap = sqrt((q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1])) - s.object_radius(o) - s.object_radius(other);
        if gap > 0.15 { continue; }
        let a = wrap(atan2(q[1] - p[1], q[0] - p[0]) - toward);
        let k = ((a + PI) / (PI / 4.0) + 0.5).floor().to_int() % 8;
        let v = 1.0 - max(gap, 0.0) / 0.15;
        if v > occ[k] { occ[k] = v; }
    }
    occ
}

// Level `l` as a 3 x 4 grid (radial x sideways): 1 where a placed
// object's centre is within a cell's reach, 0 where the cell is free.
fn occupancy(s, l) {
    let t = s.table(l);
    let occ = [];
    for i in 0..3 {
        for j in 0..4 {
            let lx = -t.hx + (i.to_float() + 0.5) * (2.0 * t.hx / 3.0);
            let ly = -t.hy + (j.to_float() + 0.5) * (2.0 * t.hy / 4.0);
            let c = s.table_point(l, lx, ly);
            let v = 0.0;
            for o in s.objects_on(l) {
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
// task(name, split, spec): `kinds` maps each object kind to its size ranges
// (m); `to` says where the objects go: "low", "high" or "split" (the first
// half of the objects, in order, to the high level, the rest to the low
// one). Cylinders are 16-20 cm tall: taller than the wrist is thick (a side
// grasp lower than ~9 cm puts the wrist into the bench), and short enough
// that the hand carrying one over the high level stays within reach.
// `eval_mix_all` is the name `metatamp plan` looks for by default.
task("train_cyl_high",   "train", #{ to: "high",  kinds: #{ cylinder: #{ radius: [0.020, 0.026], height: [0.16, 0.20] } } });
task("train_bowl_low",   "train", #{ to: "low",   kinds: #{ bowl: #{ radius: [0.030, 0.034], height: [0.04, 0.06] } } });
task("train_mix_split",  "train", #{ to: "split", kinds: #{ cylinder: #{ radius: [0.020, 0.026], height: [0.16, 0.20] },
                                                           bowl: #{ radius: [0.030, 0.034], height: [0.04, 0.06] } } });
task("eval_mix_all",     "eval",  #{ to: "split", kinds: #{ cylinder: #{ radius: [0.021, 0.025], height: [0.16, 0.20] },
                                                           bowl: #{ radius: [0.031, 0.035], height: [0.04, 0.06] } } });
task("eval_high",        "eval",  #{ to: "high",  kinds: #{ cylinder: #{ radius: [0.021, 0.025], height: [0.16, 0.20] },
                                                           bowl: #{ radius: [0.031, 0.035], height: [0.04, 0.06] } } });
// Stacking on the low level (`to: "stack"`): the objects come in pairs, an
// even number of them; the first of each pair (a base: a kind of `bases`)
// goes onto shelf_low, the second (a kind of `tops`) onto the base's top:
// a cylinder on a cylinder (a tower of 32-40 cm) or in a bowl.
task("train_stack",      "train", #{ to: "stack", bases: ["cylinder", "bowl"], tops: ["cylinder"],
                                     kinds: #{ cylinder: #{ radius: [0.020, 0.026], height: [0.16, 0.20] },
                                               bowl: #{ radius: [0.030, 0.034], height: [0.04, 0.06] } } });
task("eval_stack",       "eval",  #{ to: "stack", bases: ["cylinder", "bowl"], tops: ["cylinder"],
                                     kinds: #{ cylinder: #{ radius: [0.021, 0.025], height: [0.16, 0.20] },
                                               bowl: #{ radius: [0.031, 0.035], height: [0.04, 0.06] } } });

// initial_state(task spec, number of objects, rng, state) -> array of objects
// #{ name, kind, radius, height, x, y, on } on the bench (`on` names the
// table an object starts on: its z is that table's top): a jittered grid.
// Each object also carries `to`, the level it must go to, and `onto`, the
// object it must be stacked on ("" for none; then `to` is unused) (read by
// initial_facts and goal_facts; the engine ignores fields it does not know).
fn initial_state(spec, n, rng, s) {
    let t = s.table("bench");
    let kinds = spec.kinds.keys();
    let rmax = 0.0;
    for k in kinds { if spec.kinds[k].radius[1] > rmax { rmax = spec.kinds[k].radius[1]; } }
    let pitch = 2.0 * rmax + 0.015;
    let nx = ((2.0 * t.hx - 0.02) / pitch).floor().to_int();
    let ny = ((2.0 * t.hy - 0.02) / pitch).floor().to_int();
    if nx * ny < n { throw "only " + (nx * ny) + " objects of this task fit on the bench, asked for " + n; }
    let stack = spec.to == "stack";
    if stack && n % 2 != 0 { throw "a stacking task stacks objects in pairs: ask for an even number of objects, got " + n; }
    let cells = [];
    for c in 0..(nx * ny) { cells.push(c); }
    // A stacking task puts the bases in the bench's front column (nearest
    // the robot) and the tops behind it: a top standing in the way of a
    // base could not be set aside (moveToGrasp takes objects from the bench
    // only), so such a problem would have no plan.
    let front = [];
    let behind = [];
    for c in 0..(nx * ny) { if c % nx == 0 { front.push(c); } else { behind.push(c); } }
    if stack && (n / 2 > front.len() || n / 2 > behind.len()) { throw "only " + (2 * min(front.len(), behind.len())) + " objects of this stacking task fit on the bench, asked for " + n; }
    let objs = [];
    for i in 0..n {
        let choice = if !stack { kinds } else if i % 2 == 0 { spec.bases } else { spec.tops };
        let kind = choice[rng.index(choice.len())];
        let k = spec.kinds[kind];
        let r = rng.uniform(k.radius[0], k.radius[1]);
        let h = rng.uniform(k.height[0], k.height[1]);
        let c = if !stack { cells.remove(rng.index(cells.len())) }
                else if i % 2 == 0 { front.remove(rng.index(front.len())) } else { behind.remove(rng.index(behind.len())) };
        let slack = pitch / 2.0 - r - 0.005;
        let lx = -(nx.to_float() * pitch) / 2.0 + (c % nx).to_float() * pitch + pitch / 2.0 + rng.uniform(-slack, slack);
        let ly = -(ny.to_float() * pitch) / 2.0 + (c / nx).to_float() * pitch + pitch / 2.0 + rng.uniform(-slack, slack);
        let p = s.table_point("bench", lx, ly);
        let to = if spec.to == "high" { "shelf_high" } else if spec.to == "low" || stack { "shelf_low" }
                 else if 2 * i < n { "shelf_high" } else { "shelf_low" };
        let onto = if stack && i % 2 == 1 { objs[i - 1].name } else { "" };
        objs.push(#{ name: kind + "_" + i, kind: kind, radius: r, height: h, x: p[0], y: p[1], on: "bench", to: to, onto: onto });
    }
    objs
}

fn initial_facts(objs) {
    let f = ["HandEmpty()"];
    for o in objs { f.push("OnTable(" + o.name + ", " + o.on + ")"); }
    for o in objs { if o.onto != "" { f.push("Stackable(" + o.onto + ")"); f.push("BaseWaiting(" + o.onto + ")"); } }
    f
}

fn goal_facts(objs) {
    let g = [];
    for o in objs {
        if o.onto != "" { g.push("On(" + o.name + ", " + o.onto + ")"); } else { g.push("OnTable(" + o.name + ", " + o.to + ")"); }
    }
    g
}
