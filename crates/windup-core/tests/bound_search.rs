//! No tick of the adversarial search reaches its iteration cap, on sizes across the C ABI's
//! range (the full grid and 200 problems a size: `cargo run --release --example bound_search`).

use windup_testkit::bound_search::{rng, search, FAMILIES};

#[test]
fn no_adversarial_tick_reaches_the_cap() {
    let mut rng = rng(11);
    // The sizes where the search found ticks at the cap before priced projections, and the corners.
    for (m, n) in [(1, 12), (2, 16), (4, 48), (6, 64), (8, 64), (32, 64), (32, 1), (1, 64)] {
        for family in FAMILIES {
            let r = search(m, n, family, 12, &mut rng);
            for (what, t) in [
                ("single level", &r.single),
                ("violators", &r.violators),
                ("prioritised", &r.prioritized),
            ] {
                assert_eq!(
                    t.at_cap, 0,
                    "{what} {m} × {n} {family}: {} ticks at the cap {}",
                    t.at_cap, t.cap
                );
            }
        }
    }
}
