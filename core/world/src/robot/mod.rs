//! The robot: a serial kinematic chain loaded from URDF.
