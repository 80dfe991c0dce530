// Hide: store a cube in the drawer and close it (the paper's five-skill sequence).
// Run: drom run scripts/hide.rhai
grab_handle();
open_drawer();
pick_cube("green");
place_in_drawer();
close_drawer();
