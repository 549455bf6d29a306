motion_model: inertial
