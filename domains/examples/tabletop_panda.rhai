// The tabletop domain (../tabletop.rhai: its operators, losses, specializers
// and tasks, unchanged) with a Franka Emika Panda instead of the bundled
// iiwa14: assets/panda.urdf, written from Franka's published kinematic
// parameters (see the comment at its top). A variant declares only its name
// and its robot (docs/domains.md, "Domain variants").
extends("../tabletop.rhai");
domain("tabletop_panda");
// The Panda's "ready" pose: the hand points straight down in front of it.
robot("panda.urdf", #{
    tool: "panda_tool",
    home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
});
