//! Collision-free motion for the robot: collision model, planner, time parameterisation.
