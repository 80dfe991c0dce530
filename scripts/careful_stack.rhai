// Careful stack: try each target in turn; a failed stack is reported and the next
// target tried, and the robot goes home if none works.
// Run: drom run scripts/careful_stack.rhai
let targets = ["blue", "green", "yellow"];
let stacked = false;
for target in targets {
    if !scene().has(target) {
        print(`${target} is not on the table, skipping it`);
        continue;
    }
    pick_cube("red");
    try {
        stack_cube(target);
        print(`red is on ${target}`);
        stacked = true;
        break;
    } catch (err) {
        // err: #{skill, called, step, line, reason}
        print(`${err.called} failed at step ${err.step}: ${err.reason}`);
    }
}
if !stacked {
    home();
    throw "could not stack the red cube on any target";
}
