// Clean up: every cube on the table goes into the drawer, however many there are
// (the paper's variable-length task). The loop asks the scene, not the planner.
// Run: drom run scripts/clean_up.rhai --scene scenes/table.yaml
let cubes = scene().objects("cube");
if cubes.is_empty() {
    print("no cubes on the table: nothing to clean up");
    return;
}
grab_handle();
open_drawer();
for cube in cubes {
    print(`storing ${cube.id} from (${cube.x}, ${cube.y})`);
    pick_cube(cube);
    place_in_drawer();
}
close_drawer();
print(`stored ${cubes.len()} cubes`);
