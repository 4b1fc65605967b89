"""oal_tracking: NatNet mocap bridge and simulator, midline geometry, trial recording and analysis."""
