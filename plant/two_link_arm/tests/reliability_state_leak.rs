//! BUG L1 (FMI layer, both FMUs; fixed): fmi2FreeInstance did not free the FMU states the importer
//! still held. FMI 2.0 (fmi2FreeInstance): "frees all the allocated memory and other resources that
//! have been allocated by the functions of the FMU interface". Measured with a counting allocator
//! (its own binary: the counter is global).
//!
//! `harness = false` (Cargo.toml): `main` runs the test alone, see
//! `reliability_support::run_alone`.

use reliability_support::*;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

fn free_instance_frees_the_fmu_states_it_handed_out() {
    let api = fmu_api!(two_link_arm; two_link_arm::Plant);
    drop(Fmu::new(api, "warm", false));
    let before = live().0;
    for _ in 0..100 {
        let f = Fmu::new(api, "leak", false);
        // A new state, deliberately not freed.
        let _ = f.get_state();
    }
    let leaked = live().0 - before;
    assert_eq!(
        leaked,
        0,
        "{} B per instance left after fmi2FreeInstance",
        leaked / 100
    );
}

fn main() {
    run_alone(
        "free_instance_frees_the_fmu_states_it_handed_out",
        free_instance_frees_the_fmu_states_it_handed_out,
    );
}
