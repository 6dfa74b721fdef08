// The tabletop domain (../tabletop.rhai, unchanged) with pybullet's own KUKA
// iiwa model, kuka_iiwa/model.urdf with its STL/OBJ meshes (not in this
// repository: `pip install pybullet==3.2.7`, then link its data folder into
// assets/ once:
//   ln -s "$(python3 -c 'import pybullet_data; print(pybullet_data.getDataPath())')" assets/pybullet_data
// ). It has no gripper: the tool point is 13.5 cm beyond lbr_iiwa_link_7's
// frame along its axis (the flange is 4.5 cm beyond it), where the bundled
// iiwa14's gripper holds objects, 9 cm past the flange.
extends("../tabletop.rhai");
domain("tabletop_pybullet_kuka");
robot("pybullet_data/kuka_iiwa/model.urdf", #{
    tool: "lbr_iiwa_link_7",
    tool_offset: [0.0, 0.0, 0.135],
    home: [0.0, 0.5, 0.0, -1.6, 0.0, 1.0416, 0.0],
});
