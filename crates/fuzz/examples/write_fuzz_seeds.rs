//! Writes the seed inputs of every fuzz target into `fuzz/corpus/<target>/seed-*`
//! (replacing earlier seeds of the same name). Run after a format change so the corpus
//! starts from inputs the parsers accept: `cargo run --release --example write_fuzz_seeds`.

fn main() -> std::io::Result<()> {
    for (target, file, data) in bodyhand_fuzz::seeds::all() {
        let dir = bodyhand_fuzz::corpus_dir(target);
        std::fs::create_dir_all(&dir)?;
        bodyhand_fileio::write_atomic(&dir.join(&file), &data)?;
        println!("{}/{file}: {} bytes", dir.display(), data.len());
    }
    Ok(())
}
