//! BVH writer. Values are written with 6 decimals: 1e-6 degree and 1e-6 length unit,
//! far below the 0.1 mm round-trip tolerance at any human scale in cm or m.

use super::Bvh;
use std::io::{self, Write};

impl Bvh {
    /// Writes HIERARCHY and MOTION, one frame per line.
    pub fn write_to(&self, w: &mut impl Write) -> io::Result<()> {
        writeln!(w, "HIERARCHY")?;
        let mut open: Vec<usize> = Vec::new();
        for (i, j) in self.joints.iter().enumerate() {
            while open.last().is_some_and(|&a| Some(a) != j.parent) {
                let a = open.pop().expect("checked non-empty");
                close_joint(self, w, a, open.len())?;
            }
            let ind = "\t".repeat(open.len());
            let kw = if j.parent.is_none() { "ROOT" } else { "JOINT" };
            writeln!(w, "{ind}{kw} {}", j.name)?;
            writeln!(w, "{ind}{{")?;
            writeln!(w, "{ind}\tOFFSET {:.6} {:.6} {:.6}", j.offset[0], j.offset[1], j.offset[2])?;
            write!(w, "{ind}\tCHANNELS {}", j.channels.len())?;
            for c in &j.channels {
                write!(w, " {}", c.name())?;
            }
            writeln!(w)?;
            open.push(i);
        }
        while let Some(a) = open.pop() {
            close_joint(self, w, a, open.len())?;
        }
        writeln!(w, "MOTION")?;
        writeln!(w, "Frames: {}", self.num_frames())?;
        // Shortest representation that reads back to the same f64.
        writeln!(w, "Frame Time: {}", self.frame_time)?;
        let mut line = String::with_capacity(self.num_channels() * 12);
        for f in 0..self.num_frames() {
            line.clear();
            for (k, v) in self.frame(f).iter().enumerate() {
                if k > 0 {
                    line.push(' ');
                }
                use std::fmt::Write as _;
                // -0.000000 reads back as 0; write it as 0 to keep files tidy.
                let v = if v.abs() < 5e-7 { 0.0 } else { *v };
                write!(line, "{v:.6}").expect("writing to a String cannot fail");
            }
            line.push('\n');
            w.write_all(line.as_bytes())?;
        }
        Ok(())
    }

    /// The whole file as a string.
    pub fn to_bvh_string(&self) -> String {
        let mut out = Vec::new();
        self.write_to(&mut out).expect("writing to a Vec cannot fail");
        String::from_utf8(out).expect("names are valid UTF-8")
    }
}

fn close_joint(bvh: &Bvh, w: &mut impl Write, j: usize, depth: usize) -> io::Result<()> {
    let ind = "\t".repeat(depth);
    if let Some(e) = bvh.joints[j].end_site {
        writeln!(w, "{ind}\tEnd Site")?;
        writeln!(w, "{ind}\t{{")?;
        writeln!(w, "{ind}\t\tOFFSET {:.6} {:.6} {:.6}", e[0], e[1], e[2])?;
        writeln!(w, "{ind}\t}}")?;
    }
    writeln!(w, "{ind}}}")
}
