// open_drawer succeeds when the drawer is open 95% or more of the 20 cm travel that
// place_in_drawer needs (its demo pulls 22 cm: the hand lags the pull by a centimetre or two).
let opening = after.drawer.opening_m;
if opening < 0.95 * 0.20 {
    if before.gripper.grasped.contains("drawer") && !after.gripper.grasped.contains("drawer") && opening < 0.05 {
        return fail("failed grasp", `the handle slipped out; drawer open ${opening * 100.0} cm`);
    }
    return fail("goal not reached", `drawer open ${opening * 100.0} cm of 20`);
}
pass()
