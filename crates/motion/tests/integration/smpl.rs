//! SMPL-family parameter files with a generated body model (never a licensed one): joint
//! positions against an independent computation written here (matrices, Rodrigues).

use bodyhand_motion::smpl::{load_smpl_clip, BodyModel, SmplParams, TIP_EXTENSION};
use npyz::WriterBuilder;
use std::path::Path;

type M3 = [[f64; 3]; 3];

fn rodrigues(v: [f64; 3]) -> M3 {
    let th = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if th < 1e-15 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = [v[0] / th, v[1] / th, v[2] / th];
    let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let kk: f64 = (0..3).map(|m| kx[i][m] * kx[m][j]).sum();
            r[i][j] = if i == j { 1.0 } else { 0.0 } + th.sin() * kx[i][j] + (1.0 - th.cos()) * kk;
        }
    }
    r
}
fn mm(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}
fn mv(a: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// A toy model with SMPL-like rest joints: joint j is the mean of 4 vertices around its
/// designed position; 60 filler vertices span the height 0..1.75 m.
struct Toy {
    parents: Vec<i64>,
    v: Vec<[f64; 3]>,
    sd: Vec<f32>, // V x 3 x B, stored as f32 to exercise dtype conversion
    jr: Vec<f64>, // J x V
    nb: usize,
}

fn design(nj: usize) -> (Vec<i64>, Vec<[f64; 3]>) {
    let body: [(i64, [f64; 3]); 22] = [
        (-1, [0.0, 0.9, 0.0]),
        (0, [0.08, 0.82, 0.0]),
        (0, [-0.08, 0.82, 0.0]),
        (0, [0.0, 1.0, 0.0]),
        (1, [0.09, 0.48, 0.0]),
        (2, [-0.09, 0.48, 0.0]),
        (3, [0.0, 1.12, 0.0]),
        (4, [0.09, 0.08, 0.0]),
        (5, [-0.09, 0.08, 0.0]),
        (6, [0.0, 1.18, 0.0]),
        (7, [0.1, 0.02, 0.12]),
        (8, [-0.1, 0.02, 0.12]),
        (9, [0.0, 1.42, 0.0]),
        (9, [0.07, 1.35, 0.0]),
        (9, [-0.07, 1.35, 0.0]),
        (12, [0.0, 1.6, 0.0]),
        (13, [0.18, 1.38, 0.0]),
        (14, [-0.18, 1.38, 0.0]),
        (16, [0.45, 1.38, 0.0]),
        (17, [-0.45, 1.38, 0.0]),
        (18, [0.7, 1.38, 0.0]),
        (19, [-0.7, 1.38, 0.0]),
    ];
    let mut parents: Vec<i64> = body.iter().map(|b| b.0).collect();
    let mut pos: Vec<[f64; 3]> = body.iter().map(|b| b.1).collect();
    if nj == 55 {
        for p in [[0.0, 1.55, 0.05], [0.03, 1.63, 0.07], [-0.03, 1.63, 0.07]] {
            parents.push(15);
            pos.push(p);
        }
    }
    for (side, s) in [(20i64, 1.0), (21, -1.0)] {
        for f in 0..5 {
            for k in 0..3 {
                parents.push(if k == 0 { side } else { pos.len() as i64 - 1 });
                pos.push([s * (0.78 + 0.03 * k as f64), 1.38, 0.04 - 0.02 * f as f64]);
            }
        }
    }
    assert_eq!(pos.len(), nj);
    (parents, pos)
}

fn toy(nj: usize, rng: &mut Lcg) -> Toy {
    let (parents, jpos) = design(nj);
    let nb = 10;
    let mut v = Vec::new();
    for p in &jpos {
        for _ in 0..4 {
            v.push([p[0] + 0.01 * rng.next(), p[1] + 0.01 * rng.next(), p[2] + 0.01 * rng.next()]);
        }
    }
    for k in 0..60 {
        v.push([0.2 * rng.next(), 1.75 * k as f64 / 59.0, 0.1 * rng.next()]);
    }
    let nv = v.len();
    let sd: Vec<f32> = (0..nv * 3 * nb).map(|_| (0.01 * rng.next()) as f32).collect();
    let mut jr = vec![0.0; nj * nv];
    for j in 0..nj {
        let w = [0.1, 0.2, 0.3, 0.4];
        for (k, wk) in w.iter().enumerate() {
            jr[j * nv + j * 4 + k] = *wk;
        }
    }
    Toy { parents, v, sd, jr, nb }
}

/// An `.npz` written as `np.savez` writes one (a zip of `.npy` files), finished on drop.
struct NpzFile(zip::ZipWriter<std::fs::File>);

impl NpzFile {
    fn create(path: &Path) -> NpzFile {
        NpzFile(zip::ZipWriter::new(std::fs::File::create(path).unwrap()))
    }

    fn array<T: npyz::AutoSerialize>(&mut self, name: &str, shape: &[u64], data: impl IntoIterator<Item = T>) {
        self.0.start_file(format!("{name}.npy"), Default::default()).unwrap();
        let mut a = npyz::WriteOptions::<T>::new().default_dtype().shape(shape).writer(&mut self.0).begin_nd().unwrap();
        a.extend(data).unwrap();
        a.finish().unwrap();
    }
}

fn write_f64(w: &mut NpzFile, name: &str, shape: &[u64], data: &[f64]) {
    w.array(name, shape, data.iter().copied());
}

fn write_model(t: &Toy, path: &Path) {
    let nv = t.v.len() as u64;
    let nj = t.parents.len() as u64;
    let mut w = NpzFile::create(path);
    write_f64(&mut w, "v_template", &[nv, 3], &t.v.concat());
    w.array::<f32>("shapedirs", &[nv, 3, t.nb as u64], t.sd.iter().copied());
    write_f64(&mut w, "J_regressor", &[nj, nv], &t.jr);
    let mut kt: Vec<i64> = t.parents.clone();
    kt.extend(0..nj as i64);
    w.array::<i64>("kintree_table", &[2, nj], kt);
}

/// Independent joint positions: shaped rest joints, then chained rotation matrices.
fn expected_joints(t: &Toy, betas: &[f64], pose: &[f64], trans: [f64; 3]) -> (Vec<[f64; 3]>, Vec<M3>, Vec<[f64; 3]>) {
    let nv = t.v.len();
    let nj = t.parents.len();
    let shaped: Vec<[f64; 3]> = (0..nv)
        .map(|v| [0, 1, 2].map(|a| t.v[v][a] + (0..t.nb).map(|b| t.sd[(v * 3 + a) * t.nb + b] as f64 * betas[b]).sum::<f64>()))
        .collect();
    let rest: Vec<[f64; 3]> = (0..nj).map(|j| [0, 1, 2].map(|a| (0..nv).map(|v| t.jr[j * nv + v] * shaped[v][a]).sum())).collect();
    let mut g: Vec<M3> = Vec::new();
    let mut p: Vec<[f64; 3]> = Vec::new();
    for j in 0..nj {
        let r = rodrigues([pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]]);
        if t.parents[j] < 0 {
            g.push(r);
            p.push(add(rest[j], trans));
        } else {
            let q = t.parents[j] as usize;
            let gj = mm(&g[q], &r);
            p.push(add(p[q], mv(&g[q], sub(rest[j], rest[q]))));
            g.push(gj);
        }
    }
    (p, g, rest)
}

fn close(a: [f64; 3], b: [f64; 3], what: &str) {
    let d = sub(a, b);
    assert!(d.iter().map(|x| x * x).sum::<f64>().sqrt() < 1e-9, "{what}: {a:?} vs {b:?}");
}

#[test]
fn amass_file_matches_an_independent_computation() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(42);
    let t = toy(52, &mut rng);
    let model_path = dir.path().join("toy_smplh.npz");
    write_model(&t, &model_path);
    let n = 5;
    let betas: Vec<f64> = (0..16).map(|_| rng.next()).collect(); // more betas than the model has
    let mut poses = vec![0.0; n * 156];
    let mut trans = vec![0.0; n * 3];
    for f in 0..n {
        for k in 0..156 {
            poses[f * 156 + k] = 0.3 * rng.next();
        }
        // AMASS world is Z-up: the root turns the model's +Y onto +Z.
        poses[f * 156] = std::f64::consts::FRAC_PI_2 + 0.1 * rng.next();
        poses[f * 156 + 1] = 0.05 * rng.next();
        for a in 0..3 {
            trans[f * 3 + a] = rng.next();
        }
    }
    let params_path = dir.path().join("walk_poses.npz");
    {
        let mut w = NpzFile::create(&params_path);
        write_f64(&mut w, "poses", &[n as u64, 156], &poses);
        write_f64(&mut w, "trans", &[n as u64, 3], &trans);
        write_f64(&mut w, "betas", &[16], &betas);
        write_f64(&mut w, "mocap_framerate", &[], &[120.0]);
    }
    let conv = load_smpl_clip(&params_path, &model_path).unwrap();
    assert_eq!(conv.world_up, "+z");
    let clip = conv.clip;
    assert_eq!(clip.fps, 120.0);
    assert_eq!(clip.frames.len(), n);
    assert!(!clip.flags.no_fingers_in_source);
    for f in 0..n {
        let tr = [trans[f * 3], trans[f * 3 + 1], trans[f * 3 + 2]];
        let (p, g, rest) = expected_joints(&t, &betas[..10], &poses[f * 156..(f + 1) * 156], tr);
        for k in 0..22 {
            close(clip.frames[f].body_pos[k], p[k], &format!("frame {f} joint {k}"));
        }
        // Left index: model joints 22..25; MANO keypoints 5..9.
        for s in 0..3 {
            close(clip.frames[f].hands[0].keypoints[5 + s], p[22 + s], "left index joint");
        }
        // Right thumb: model joints 37 + 12.. ; MANO keypoints 1..5, tip extrapolated.
        let th = 37 + 12;
        close(clip.frames[f].hands[1].keypoints[3], p[th + 2], "right thumb IP");
        let tip = add(p[th + 2], mv(&g[th + 2], sub(rest[th + 2], rest[th + 1]).map(|x| x * TIP_EXTENSION)));
        close(clip.frames[f].hands[1].keypoints[4], tip, "right thumb tip");
        close(clip.frames[f].hands[0].keypoints[0], p[20], "left wrist keypoint");
    }
    // Height: the shaped mesh's extent along the model's Y.
    let model = BodyModel::load(&model_path).unwrap();
    assert!((clip.subject_height - model.height(&betas)).abs() < 1e-12);
    assert!(clip.subject_height > 1.6 && clip.subject_height < 1.9);
}

#[test]
fn grab_layout_smplx_y_up_world_is_converted() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(7);
    let t = toy(55, &mut rng);
    let model_path = dir.path().join("toy_smplx.npz");
    write_model(&t, &model_path);
    let n = 3;
    let mut parts: Vec<(&str, usize, Vec<f64>)> =
        vec![("global_orient", 3, vec![]), ("body_pose", 63, vec![]), ("left_hand_pose", 45, vec![]), ("right_hand_pose", 45, vec![])];
    for p in &mut parts {
        p.2 = (0..n * p.1).map(|_| 0.2 * rng.next()).collect();
    }
    let transl: Vec<f64> = (0..n * 3).map(|_| rng.next()).collect();
    let params_path = dir.path().join("s1_apple.npz");
    {
        let mut w = NpzFile::create(&params_path);
        for (name, width, data) in &parts {
            write_f64(&mut w, &format!("body.params.{name}"), &[n as u64, *width as u64], data);
        }
        write_f64(&mut w, "body.params.transl", &[n as u64, 3], &transl);
        write_f64(&mut w, "framerate", &[], &[30.0]);
    }
    let params = SmplParams::load(&params_path).unwrap();
    assert_eq!((params.layout, params.joints_per_frame), ("grab", 55));
    let conv = load_smpl_clip(&params_path, &model_path).unwrap();
    assert_eq!(conv.world_up, "+y");
    for f in 0..n {
        let mut pose = vec![0.0; 165];
        pose[0..3].copy_from_slice(&parts[0].2[f * 3..f * 3 + 3]);
        pose[3..66].copy_from_slice(&parts[1].2[f * 63..f * 63 + 63]);
        pose[75..120].copy_from_slice(&parts[2].2[f * 45..f * 45 + 45]);
        pose[120..165].copy_from_slice(&parts[3].2[f * 45..f * 45 + 45]);
        let (p, _, _) = expected_joints(&t, &[0.0; 10], &pose, [transl[f * 3], transl[f * 3 + 1], transl[f * 3 + 2]]);
        // Y-up world, facing +Z: canonical (x, y, z) = (z, x, y).
        let c = |v: [f64; 3]| [v[2], v[0], v[1]];
        for k in 0..22 {
            close(conv.clip.frames[f].body_pos[k], c(p[k]), &format!("frame {f} joint {k}"));
        }
        // Left little finger (model finger 2 at 25 + 6) -> MANO little1 (keypoint 17).
        close(conv.clip.frames[f].hands[0].keypoints[17], c(p[25 + 6]), "left little MCP");
    }
}

#[test]
fn bad_body_model_and_params_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(3);
    let t = toy(52, &mut rng);
    let model_path = dir.path().join("m.npz");
    write_model(&t, &model_path);
    let p = dir.path().join("p.npz");
    {
        let mut w = NpzFile::create(&p);
        write_f64(&mut w, "poses", &[2, 165], &vec![0.0; 330]);
        write_f64(&mut w, "trans", &[2, 3], &[0.0; 6]);
        write_f64(&mut w, "mocap_framerate", &[], &[60.0]);
    }
    let e = load_smpl_clip(&p, &model_path).unwrap_err().to_string();
    assert!(e.contains("55 pose joints") && e.contains("52 joints"), "{e}");
    let e = load_smpl_clip(&model_path, &model_path).unwrap_err().to_string();
    assert!(e.contains("m.npz") && e.contains("neither AMASS"), "{e}");
    std::fs::write(dir.path().join("junk.npz"), b"not a zip").unwrap();
    let e = BodyModel::load(&dir.path().join("junk.npz")).unwrap_err().to_string();
    assert!(e.contains("junk.npz") && e.contains("not a readable .npz"), "{e}");
}
