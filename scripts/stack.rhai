// Stack: put the red cube on the blue one (the paper's Stack task).
// Run: drom run scripts/stack.rhai
pick_cube("red");
stack_cube("blue");
