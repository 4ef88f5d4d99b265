"""Robot skills: the mobile manipulator, navigation and (later) the action skills the planner calls."""
