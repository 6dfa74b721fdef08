//! Native RRT-Connect (Kuffner & LaValle 2000) motion-planner plugin.
