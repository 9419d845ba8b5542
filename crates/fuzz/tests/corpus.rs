//! Replays every checked-in fuzz input (`fuzz/corpus/<target>/`, found and minimized by
//! `cargo xtask fuzz`, crash reproducers included) through its target on the stable
//! toolchain: a parser that once panicked, or an invariant that once broke, fails here.

use bodyhand_fuzz::{corpus_dir, TARGETS};

#[test]
fn every_corpus_input_passes_its_target() {
    let mut total = 0;
    for t in TARGETS {
        let dir = corpus_dir(t.name);
        let mut files: Vec<_> =
            std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).map(|e| e.unwrap().path()).collect();
        files.sort();
        assert!(!files.is_empty(), "{}: no corpus", dir.display());
        for f in &files {
            let data = std::fs::read(f).unwrap();
            if std::panic::catch_unwind(|| (t.run)(&data)).is_err() {
                panic!("{}: target {} panics on it", f.display(), t.name);
            }
        }
        total += files.len();
    }
    assert!(total >= TARGETS.len());
}

#[test]
fn the_seed_inputs_are_accepted_by_their_parsers() {
    // A corpus of refused inputs only would never reach the code behind the parsers'
    // first checks; each target's seeds include inputs its parser accepts.
    let seeds = bodyhand_fuzz::seeds::all();
    for t in TARGETS {
        assert!(seeds.iter().any(|(name, _, _)| *name == t.name), "no seed for {}", t.name);
    }
    for (name, file, data) in &seeds {
        assert!(bodyhand_fuzz::seeds::accepted(name, data), "{name}/{file} is refused by its parser");
    }
}
