// place_in_drawer succeeds when the object is inside the drawer's volume and the drawer
// has not been displaced. `args.held`: the cube the skill started holding.
let id = args.held;
if type_of(id) == "()" {
    return fail("failed grasp", "the hand held nothing when the skill started");
}
if after.gripper.holding.contains(id) {
    return fail("placement failure", `${id} was never released`);
}
let later = wait(1.0);
if !later.drawer.inside.contains(id) {
    return fail("placement failure", `${id} is not inside the drawer (it is at ${later.objects[id].x}, ${later.objects[id].y}, ${later.objects[id].z})`);
}
let moved = (later.drawer.opening_m - before.drawer.opening_m).abs();
if moved > 0.01 {
    return fail("collision", `the drawer was moved ${moved * 100.0} cm`);
}
pass()
