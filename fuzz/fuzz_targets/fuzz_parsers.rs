//! One libFuzzer binary for every target of `bodyhand-fuzz`; the target is named by the
//! environment variable `BODYHAND_FUZZ_TARGET` (`cargo xtask fuzz` sets it).
#![no_main]

use std::sync::OnceLock;

fn chosen() -> &'static bodyhand_fuzz::Target {
    static T: OnceLock<&'static bodyhand_fuzz::Target> = OnceLock::new();
    T.get_or_init(|| {
        let name = std::env::var("BODYHAND_FUZZ_TARGET").unwrap_or_default();
        bodyhand_fuzz::target(&name).unwrap_or_else(|| {
            let names: Vec<&str> = bodyhand_fuzz::TARGETS.iter().map(|t| t.name).collect();
            eprintln!("BODYHAND_FUZZ_TARGET='{name}' is not a target ({})", names.join(", "));
            std::process::exit(2)
        })
    })
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    (chosen().run)(data);
});
