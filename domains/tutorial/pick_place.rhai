// pick_place.rhai — the tutorial's domain (docs/tutorial.md): move cylinders
// from the table on the robot's right to the table on its left.
// Four operators, two pairs (θ = [x, y, z, yaw, pitch], the tool's pose):
//   moveToGrasp(?o)      move the empty hand to a side grasp of ?o
//   grasp(?o)            close the fingers on ?o and lift it to θ
//   moveToPlace(?o, ?t)  carry ?o to a pose above table ?t
//   place(?o, ?t)        lower ?o onto ?t and let it go
// One hand-crafted specializer per operator. domains/shelf.rhai and
// domains/tabletop.rhai are the full-size versions of every piece.

domain("pick_place");

// ---------------------------------------------------------------- types, the scene
object_type("table");
object_type("object");
constant("right", "table");                  // a table name must be a `table` constant ...
constant("left", "table");
const RIGHT_YAW = -0.785398163397448;        // -π/4
const LEFT_YAW = 0.785398163397448;          //  π/4
// ... and a declared box: its top centred at (x, y, z), local +x turned by yaw
table("right", #{ x: 0.67 * cos(RIGHT_YAW), y: 0.67 * sin(RIGHT_YAW), z: 0.0, yaw: RIGHT_YAW, half_x: 0.12, half_y: 0.15 });
table("left",  #{ x: 0.67 * cos(LEFT_YAW),  y: 0.67 * sin(LEFT_YAW),  z: 0.0, yaw: LEFT_YAW,  half_x: 0.12, half_y: 0.15 });

// ---------------------------------------------------------------- predicates
// predicate(name, argument types, loss function: "" for a purely symbolic one)
predicate("OnTable", ["object", "table"], "loss_on_table");
predicate("HandEmpty", [], "");
predicate("Holding", ["object"], "loss_holding");
predicate("AtGrasp", ["object"], "loss_at_grasp");
predicate("AtPlace", ["object", "table"], "loss_at_place");
predicate("Obstructs", ["object", "object"], "");   // the search adds it when ?b blocks a motion for ?o
infeasibility("Obstructs");                          // ... because this line says so

// ---------------------------------------------------------------- operators
let lower = [-0.2, -1.0, -0.1, -3.1416, -0.2];
let upper = [1.0, 1.0, 0.8, 3.1416, 1.7708];
let pose = #{ names: ["x", "y", "z", "yaw", "pitch"], lower: lower, upper: upper };

operator("moveToGrasp", #{
    args: ["?o: object"], params: pose,
    pre: ["HandEmpty()", "OnTable(?o, right)", "forall ?b: object. not Obstructs(?b, ?o)"],
    add: ["AtGrasp(?o)"],
    del: ["forall ?x: object. AtGrasp(?x)"],
    apply: "apply_move", motion: true, depart: 0.04, approach: 0.05,
    specializers: ["grasp_front"],
    sampler: "sample_grasp",
    learned: #{ count: 2, base: "frame_grasp", scale: [0.05, 0.05, 0.08, 3.1416, 0.1], init_scale: 1.0, bound: true, turn: ["x", "y", "yaw"] },
});

operator("grasp", #{
    args: ["?o: object"], params: pose,
    pre: ["HandEmpty()", "AtGrasp(?o)", "OnTable(?o, right)"],
    add: ["Holding(?o)"],
    del: ["HandEmpty()", "AtGrasp(?o)", "OnTable(?o, right)", "forall ?x: object. Obstructs(?o, ?x)"],
    apply: "apply_grasp", motion: true,
    specializers: ["lift"],
    sampler: "sample_lift",
    learned: #{ count: 1, base: "frame_here_up", scale: [0.02, 0.02, 0.07, 0.05, 0.05], init_scale: 1.0, bound: true },
});

operator("moveToPlace", #{
    args: ["?o: object", "?t: table"], params: pose,
    pre: ["Holding(?o)"],
    add: ["AtPlace(?o, ?t)"],
    del: ["forall ?x: table. AtPlace(?o, ?x)"],
    apply: "apply_move", motion: true,
    specializers: ["above_free_spot"],
    sampler: "sample_above",
    learned: #{ count: 2, base: "frame_above", scale: [0.15, 0.15, 0.03, 3.1416, 0.05], init_scale: 1.0, bound: true },
});

operator("place", #{
    args: ["?o: object", "?t: table"], params: pose,
    pre: ["Holding(?o)", "AtPlace(?o, ?t)"],
    add: ["OnTable(?o, ?t)", "HandEmpty()"],
    del: ["Holding(?o)", "AtPlace(?o, ?t)"],
    apply: "apply_place", motion: true,
    specializers: ["lower_onto"],
    sampler: "sample_lower",
    learned: #{ count: 1, base: "lower_onto", scale: [0.02, 0.02, 0.03, 0.05, 0.05], init_scale: 1.0, bound: true },
});

// ---------------------------------------------------------------- constants (visible in functions)
const PI = 3.14159265358979;
const FINGER_GAP = 0.06;    // between the fingers' inner faces
const LIFT = 0.08;          // grasp lifts by 8 cm (legal: 6..20 cm)
const HOVER = 0.05;         // moveToPlace holds the object's bottom 5 cm above the table (legal: 2..8)
const MARGIN = 0.02;        // placed objects keep 2 cm from the edges and from each other

// ---------------------------------------------------------------- apply(world, args, θ) -> bool
// false only when move_to fails (IK unreachable); the losses judge the rest.
fn apply_move(w, args, th) { w.move_to(th) }
fn apply_grasp(w, args, th) {
    // a side grasp of the cylinder: the tool point within 1 cm of its axis, 25-80 % of its height up, level within 0.1 rad
    if w.held() == "" && w.side_grasp_legal(args[0], #{ offset: 0.01, low: 0.25, high: 0.8, pitch: 0.1 }) { w.attach(args[0]); }   // else it closes on nothing
    w.move_to(th)
}
fn apply_place(w, args, th) {
    if !w.move_to(th) { return false; }
    w.release();
    true
}

// ---------------------------------------------------------------- predicate losses
// loss(θ, state, args) >= 0, zero exactly when the fluent holds; θ holds
// dual numbers, so write plain arithmetic and the engine gets ∂L/∂θ.
fn pen(v) { hinge(v) * 100.0 }                 // a violation v > 0 (m or rad), in cm
fn dist2(dx, dy) { sqrt(dx * dx + dy * dy + 1e-12) }
fn away(th, s, o) {                            // the tool point's distance from ?o
    let p = s.object_pos(o);
    sqrt(square(th[0] - p[0]) + square(th[1] - p[1]) + square(th[2] - p[2] - 0.08) + 1e-12)
}

// A side grasp: ?o between the fingers, at 25..80 % of its height, level.
fn loss_at_grasp(th, s, args) {
    let o = args[0];
    let p = s.object_pos(o);
    let d = s.object_dims(o);
    let dx = p[0] - th[0];
    let dy = p[1] - th[1];
    let along = dx * cos(th[3]) + dy * sin(th[3]);
    let across = dy * cos(th[3]) - dx * sin(th[3]);
    let z = th[2] - p[2];
    pen(abs(across) - (FINGER_GAP / 2.0 - d.radius - 0.001)) + pen(abs(along) - 0.009)
        + pen(0.25 * d.height - z) + pen(z - 0.8 * d.height) + pen(abs(th[4]) - 0.1)
        + pen(s.reach_error(th))
}

// ?o held, lifted 6..20 cm straight up from where it was grasped.
fn loss_holding(th, s, args) {
    if s.held() != args[0] { return 1.0 + away(th, s, args[0]); }
    let g = s.grasp_pose(args[0]);
    let dz = th[2] - g[2];
    pen(abs(th[0] - g[0]) - 0.01) + pen(abs(th[1] - g[1]) - 0.01) + pen(0.06 - dz) + pen(dz - 0.20)
}

// Inside ?t's edges and clear of the objects already on it (q: ?o's bottom centre).
fn placement_loss(s, o, q, t) {
    let rad = s.object_radius(o);
    let dx = q[0] - t.x;
    let dy = q[1] - t.y;
    let loss = pen(abs(t.c * dx + t.s * dy) + rad + MARGIN - t.hx) + pen(abs(t.c * dy - t.s * dx) + rad + MARGIN - t.hy);
    for other in s.objects_on(t.name) {
        if other != o {
            let p = s.object_pos(other);
            loss += pen(rad + s.object_radius(other) + MARGIN - dist2(q[0] - p[0], q[1] - p[1]));
        }
    }
    loss
}

// The held object 2..8 cm above ?t, over a free part of it.
fn loss_at_place(th, s, args) {
    let o = args[0];
    if s.held() != o { return 1.0 + away(th, s, o); }
    let q = tool_point(th, s.held_offset());
    let t = s.table(args[1]);
    placement_loss(s, o, q, t) + pen(0.02 - (q[2] - t.z)) + pen((q[2] - t.z) - 0.08)
}

// ?o on ?t: checked where it rests (a goal check), or, just after `place`,
// where θ let it go (released 2..12 mm above the top, inside, clear).
fn loss_on_table(th, s, args) {
    let o = args[0];
    let t = s.table(args[1]);
    if s.released() != o {
        let p = s.object_pos(o);
        let q = [dual(p[0]), dual(p[1]), dual(p[2])];
        let rest = placement_loss(s, o, q, t) + pen(abs(p[2] - t.z) - 0.015);
        if rest > 0.0 { return rest + 0.1 * (1.0 + away(th, s, o)); }   // never a flat band
        return rest;
    }
    let q = tool_point(th, s.released_offset());
    placement_loss(s, o, q, t) + pen(abs(q[2] - t.z - 0.007) - 0.005)
}

// ---------------------------------------------------------------- hand-crafted specializers
// σ(state, args, step) -> θ: one rule per operator.
fn grasp_front(s, args, step) {                 // from the robot's side, at half height
    let p = s.object_pos(args[0]);
    let b = s.base_position();
    [p[0], p[1], p[2] + 0.5 * s.object_dims(args[0]).height, atan2(p[1] - b[1], p[0] - b[0]), 0.0]
}
fn lift(s, args, step) { let e = s.ee_theta(); [e[0], e[1], e[2] + LIFT, e[3], e[4]] }
fn above_free_spot(s, args, step) {             // the first free spot of a 3 x 3 grid of ?t
    let t = s.table(args[1]);
    let rad = s.object_radius(args[0]);
    let spot = s.table_point(args[1], 0.0, 0.0);
    for lx in [0.0, -0.06, 0.06] {
        for ly in [0.0, -0.07, 0.07] {
            let p = s.table_point(args[1], lx, ly);
            let free = true;
            for other in s.objects_on(args[1]) {
                let q = s.object_pos(other);
                if dist2(q[0] - p[0], q[1] - p[1]) < rad + s.object_radius(other) + MARGIN + 0.005 { free = false; }
            }
            if free { return hand_over(s, args[0], [p[0], p[1], t.z + HOVER]); }
        }
    }
    hand_over(s, args[0], [spot[0], spot[1], t.z + HOVER])
}
fn lower_onto(s, args, step) {                  // down until the object's bottom is 7 mm above the top
    let e = s.ee_theta();
    if s.held() != args[0] { return [e[0], e[1], e[2] - HOVER, e[3], e[4]]; }
    let q = s.held_object_pos_now();
    [e[0], e[1], e[2] - (q[2] - s.table(args[1]).z) + 0.007, e[3], e[4]]
}
// The hand pose, facing `target` from the robot at the current pitch, that
// puts the held object's bottom centre at `target`.
fn hand_over(s, o, target) {
    let b = s.base_position();
    let yaw = atan2(target[1] - b[1], target[0] - b[0]);
    let pitch = s.ee_theta()[4];
    if s.held() != o { return [target[0], target[1], target[2] + 0.1, yaw, pitch]; }
    let r = pose_point([0.0, 0.0, 0.0, yaw, pitch], s.held_offset());
    [target[0] - r[0], target[1] - r[1], target[2] - r[2], yaw, pitch]
}

// ---------------------------------------------------------------- random samplers (the random baseline)
// sampler(state, args, rng) -> θ: legal-looking θ drawn at random.
fn sample_grasp(s, args, rng) {
    let p = s.object_pos(args[0]);
    let h = s.object_dims(args[0]).height;
    [p[0], p[1], p[2] + rng.uniform(0.25, 0.8) * h, rng.uniform(-PI, PI), 0.0]
}
fn sample_lift(s, args, rng) { let e = s.ee_theta(); [e[0], e[1], e[2] + rng.uniform(0.06, 0.20), e[3], e[4]] }
fn sample_above(s, args, rng) {
    let t = s.table(args[1]);
    let p = s.table_point(args[1], rng.uniform(-t.hx, t.hx), rng.uniform(-t.hy, t.hy));
    hand_over(s, args[0], [p[0], p[1], t.z + rng.uniform(0.02, 0.08)])
}
fn sample_lower(s, args, rng) { lower_onto(s, args, 0) }

// ---------------------------------------------------------------- learned specializers
// θ = frame + scale ⊙ tanh(network output): the frames the networks start from.
fn frame_grasp(s, args, step) { grasp_front(s, args, step) }
fn frame_here_up(s, args, step) { let e = s.ee_theta(); [e[0], e[1], e[2] + 0.13, e[3], e[4]] }
fn frame_above(s, args, step) {
    let t = s.table(args[1]);
    hand_over(s, args[0], [t.x, t.y, t.z + HOVER])
}
// features(state, args, step) -> array of floats: the networks' input.
fn features(s, args, step) {
    let f = s.ee_theta();
    f += s.object_features(args[0]);
    for o in s.objects() { f += s.object_features(o); }
    f += [s.held_index() * 1.0];
    f
}

// ---------------------------------------------------------------- tasks and problems
// task(name, "train" | "eval", spec): spec is any map, handed to initial_state.
task("train_cyl", "train", #{ radius: [0.020, 0.026], height: [0.18, 0.22] });
task("eval_cyl",  "eval",  #{ radius: [0.022, 0.025], height: [0.18, 0.22] });

// n cylinders on the right table, in distinct cells of a 3 x 3 grid.
fn initial_state(spec, n, rng, s) {
    let cells = [0, 1, 2, 3, 4, 5, 6, 7, 8];
    let objs = [];
    for i in 0..n {
        let c = cells.remove(rng.index(cells.len()));
        let p = s.table_point("right", (c % 3 - 1) * 0.07, (c / 3 - 1) * 0.09);
        objs.push(#{ name: "cyl_" + i, kind: "cylinder", on: "right", x: p[0], y: p[1],
                     radius: rng.uniform(spec.radius[0], spec.radius[1]), height: rng.uniform(spec.height[0], spec.height[1]) });
    }
    objs
}
fn initial_facts(objs) {
    let f = ["HandEmpty()"];
    for o in objs { f.push("OnTable(" + o.name + ", right)"); }
    f
}
fn goal_facts(objs) {
    let g = [];
    for o in objs { g.push("OnTable(" + o.name + ", left)"); }
    g
}
