// stack_cube succeeds when the cube that was in the hand rests on the target cube for
// 5 s of simulated time without toppling. `args.target`: the target; `args.held`: the
// cube the skill started holding.
let top = args.held;
if type_of(top) == "()" {
    return fail("failed grasp", "the hand held nothing when the skill started");
}
let base = args.target;
if after.gripper.holding.contains(top) {
    return fail("placement failure", `${top} was never released`);
}
let later = wait(5.0);
let t = later.objects[top];
let b = later.objects[base];
let off = ((t.x - b.x) ** 2 + (t.y - b.y) ** 2).sqrt();
let height = t.z - b.z;
if t.tilt_deg > 10.0 || (height - 0.05).abs() > 0.01 || off > 0.025 {
    if t.z < 0.01 {
        return fail("placement failure", `${top} fell to the table (${off * 100.0} cm off ${base})`);
    }
    return fail("placement failure", `${top} is not resting square on ${base}: ${off * 100.0} cm off, tilted ${t.tilt_deg}°`);
}
let moved = ((b.x - before.objects[base].x) ** 2 + (b.y - before.objects[base].y) ** 2).sqrt();
if moved > 0.02 || b.tilt_deg > 10.0 {
    return fail("collision", `${base} was knocked ${moved * 100.0} cm`);
}
pass()
