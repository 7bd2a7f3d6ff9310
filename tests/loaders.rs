//! Every loader of a file format meets thousands of seeded mutations of a valid file (flipped,
//! inserted and deleted bytes, truncations, and header numbers pushed to their limits) and answers
//! each with a value or an error, never a panic and never an allocation the bytes do not back. The
//! cheap, deterministic cousins of cargo-fuzz targets, run in CI: the checkpoint, the dataset, the
//! npz archive, the joint map, the path file and `edit`'s constraints file. (The BVH reader has its own in `tests/bvh.rs`.)

use std::io::Write;
use std::path::Path;

use manifold_model::checkpoint::{Checkpoint, Named};
use manifold_model::npz;
use manifold_motion::constraints;
use manifold_motion::dataset::{self, PrepareOptions};
use manifold_motion::path::{GroundPath, Preset};
use manifold_motion::retarget::JointMap;

/// xorshift64: the same mutations on every run.
struct Mutator(u64);

impl Mutator {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// One to four edits, most of them in the first `hot` bytes, where the headers are.
    fn mutate(&mut self, valid: &[u8], hot: usize, alphabet: &[u8]) -> Vec<u8> {
        let mut bytes = valid.to_vec();
        for _ in 0..1 + self.below(4) {
            if bytes.is_empty() {
                break;
            }
            let span = if self.below(4) == 0 { bytes.len() } else { hot.min(bytes.len()) };
            let at = self.below(span);
            match self.below(6) {
                0 => bytes[at] = alphabet[self.below(alphabet.len())],
                1 => {
                    bytes.remove(at);
                }
                2 => bytes.insert(at, alphabet[self.below(alphabet.len())]),
                3 => bytes.truncate(at),
                // A run of 0xff or of digits: the largest lengths and counts a header can state.
                4 => bytes.splice(at..(at + 8).min(bytes.len()), [0xff; 8]).for_each(drop),
                _ => bytes.splice(at..at, *b"99999999999").for_each(drop),
            }
        }
        bytes
    }
}

/// Puts `count` mutations of `valid` through `refuses` (true when the loader returns an error) and
/// says how many it refused: a panic fails the test on the spot.
fn refusals(
    what: &str,
    seed: u64,
    count: usize,
    valid: &[u8],
    hot: usize,
    alphabet: &[u8],
    refuses: impl Fn(Vec<u8>) -> bool,
) -> usize {
    let mut m = Mutator(seed);
    let refused = (0..count).filter(|_| refuses(m.mutate(valid, hot, alphabet))).count();
    eprintln!("{what}: {refused} of {count} mutations refused");
    refused
}

const TEXT: &[u8] = b" \t\n{}[]()=:,.'\"-+0123456789eEabcxyzTrueFalsenull_";

fn every_byte() -> Vec<u8> {
    (0..=255).collect()
}

#[test]
fn checkpoints_never_panic() {
    let checkpoint = Checkpoint {
        arch: "footstepper".into(),
        params: vec![
            Named {
                name: "layer1.weight".into(),
                shape: vec![4, 3, 5],
                data: (0..60).map(|i| i as f32 * 0.1).collect(),
            },
            Named { name: "layer1.bias".into(), shape: vec![4], data: vec![0.5; 4] },
        ],
        mean: vec![0.0; 73],
        std: vec![1.0; 73],
        meta: [("epoch".to_string(), "3".to_string()), ("log".to_string(), "1,4,0.5,0.25,1.000".to_string())].into(),
        ..Checkpoint::default()
    };
    let path = std::env::temp_dir().join(format!("manifold-loaders-{}.safetensors", std::process::id()));
    checkpoint.write(&path).unwrap();
    let valid = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(Checkpoint::parse(&valid, &path).unwrap().params, checkpoint.params);
    // Found by cargo-fuzz: a checkpoint with no parameters wrote `params = ""`, which read back as
    // one parameter with an empty name.
    let empty = Checkpoint { params: Vec::new(), ..checkpoint.clone() };
    empty.write(&path).unwrap();
    assert_eq!(Checkpoint::read(&path).unwrap().params, []);
    // Also from cargo-fuzz: a NaN weight loaded silently; it is refused, naming the tensor.
    let mut damaged = checkpoint.clone();
    damaged.params[0].data[3] = f32::NAN;
    damaged.write(&path).unwrap();
    let error = Checkpoint::read(&path).unwrap_err().to_string();
    assert!(error.contains("param/layer1.weight") && error.contains("NaN at index 3"), "{error}");
    std::fs::remove_file(&path).ok();
    let refused = refusals("checkpoint", 0x1234_5678_9abc_def1, 3000, &valid, 600, &every_byte(), |bytes| {
        Checkpoint::parse(&bytes, Path::new("mutated.safetensors")).is_err()
    });
    assert!(refused > 1500, "most mutations must be refused: {refused} of 3000");
}

#[test]
fn datasets_never_panic() {
    let mut data = dataset::synthetic(&PrepareOptions::default());
    let keep = 2;
    let size = data.window(0).len();
    data.windows.truncate(keep * size);
    data.window_file.truncate(keep);
    data.window_start.truncate(keep);
    data.window_mirrored.truncate(keep);
    data.window_split.truncate(keep);
    let path = std::env::temp_dir().join(format!("manifold-loaders-{}-data.safetensors", std::process::id()));
    dataset::write(&data, &path).unwrap();
    let valid = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(dataset::parse(&valid, &path).unwrap().len(), keep);
    // A dataset that parses but disagrees with itself is refused, naming what disagrees, instead of
    // panicking later in the trainer or the viewer.
    type Break = fn(&mut dataset::Dataset);
    let broken: [(&str, Break); 10] = [
        ("names file 99", |d| d.window_file[1] = 99),
        ("must be positive", |d| d.step = 0),
        ("flags other than 0 and 1", |d| d.window_split[0] = 2),
        ("deviation", |d| d.std[5] = 0.0),
        ("metadata `turning` is \"NaN\"", |d| d.turning = f32::NAN),
        ("metadata `root_weight` is \"-1\"", |d| d.root_weight = -1.0),
        ("metadata `arm_mix` is \"2\"", |d| d.arm_mix = 2.0),
        ("metadata `reverse` is \"-0.5\"", |d| d.reverse = -0.5),
        ("written by a newer build than this one", |d| d.features_version = manifold_motion::features::VERSION + 1),
        ("metadata `features_version` is \"0\"", |d| d.features_version = 0),
    ];
    for (says, breaks) in broken {
        let mut bad = data.clone();
        breaks(&mut bad);
        dataset::write(&bad, &path).unwrap();
        let error = dataset::read(&path).err().unwrap_or_else(|| panic!("a dataset whose {says} was accepted"));
        assert!(error.to_string().contains(says), "{error}");
    }
    std::fs::remove_file(&path).ok();
    // The writer cannot disagree with itself about the window length; an edited header can.
    let key = b"\"window\":\"240\"";
    let at = valid.windows(key.len()).position(|w| w == key).expect("the window length in the metadata");
    let mut edited = valid.clone();
    edited[at + 10..at + 13].copy_from_slice(b"120");
    let error = dataset::parse(&edited, &path).expect_err("a window length the tensors disagree with");
    assert!(error.to_string().contains("window values for 2 windows"), "{error}");
    // A dataset from before the features version was recorded was computed by version 1.
    assert_eq!(dataset::parse(&valid, &path).unwrap().features_version, manifold_motion::features::VERSION);
    let key = b"\"features_version\":";
    let at = valid.windows(key.len()).position(|w| w == key).expect("the features version in the metadata");
    let mut unrecorded = valid.clone();
    unrecorded[at + 1..at + 9].copy_from_slice(b"unknown_");
    assert_eq!(dataset::parse(&unrecorded, &path).unwrap().features_version, 1);
    // Whatever a mutation leaves that still parses is usable to the end: every window and its file.
    let refused = refusals("dataset", 0x0bad_cafe_f00d_0001, 1500, &valid, 2000, &every_byte(), |bytes| {
        let Ok(data) = dataset::parse(&bytes, Path::new("mutated.safetensors")) else { return true };
        for n in 0..data.len() {
            assert_eq!(data.window(n).len(), 73 * data.window);
            let _ = &data.files[data.window_file[n] as usize];
        }
        false
    });
    assert!(refused > 300, "most header mutations must be refused: {refused} of 1500");
}

#[test]
fn npz_archives_never_panic() {
    let mut archive = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let header = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend((header.len() as u16).to_le_bytes());
    npy.extend(header.as_bytes());
    npy.extend((0..6).flat_map(|i| (i as f32).to_le_bytes()));
    let stored = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    archive.start_file("W.npy", stored).unwrap();
    archive.write_all(&npy).unwrap();
    let valid = archive.finish().unwrap().into_inner();
    let path = Path::new("valid.npz");
    assert_eq!(npz::parse(std::io::Cursor::new(&valid), path).unwrap()["W"].shape, [2, 3]);
    let refused = refusals("npz", 0x5eed_0000_0000_0007, 3000, &valid, valid.len(), &every_byte(), |bytes| {
        npz::parse(std::io::Cursor::new(bytes), Path::new("mutated.npz")).is_err()
    });
    assert!(refused > 1500, "most mutations must be refused: {refused} of 3000");
}

#[test]
fn joint_maps_never_panic() {
    let valid = JointMap::bandai().to_toml();
    assert!(JointMap::parse_toml(&valid, Path::new("bandai.toml")).is_ok());
    let refused = refusals("joint map", 0xfeed_beef_0000_0003, 3000, valid.as_bytes(), valid.len(), TEXT, |bytes| {
        JointMap::parse_toml(&String::from_utf8_lossy(&bytes), Path::new("mutated.toml")).is_err()
    });
    assert!(refused > 300, "mutations must often be refused: {refused} of 3000");
}

/// Names from files (a map's name, joint names) with quotes, backslashes and control characters
/// write as TOML strings that read back the same, never as anything else.
#[test]
fn joint_maps_write_hostile_names_as_strings() {
    use manifold_motion::retarget::Source;
    let mut map = JointMap::bandai();
    map.name = "rig \"x\" \\ \u{1b}[31m\nup = \"-z\"".into();
    map.sources[0] = Source::Joint("hips\"\n[end_sites]\tLeftToeBase = \"x\"".into());
    map.sources[4] = Source::EndSite("foot\\l\u{7}".into());
    let text = map.to_toml();
    let again = JointMap::parse_toml(&text, Path::new("hostile.toml")).unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(again, map, "{text}");
}

#[test]
fn path_files_never_panic() {
    let points: Vec<String> = Preset::StopGo
        .path(1.3, 10.0)
        .points
        .iter()
        .map(|p| format!("{{\"x\": {}, \"z\": {}, \"wait\": {}}}", p.x, p.z, p.wait.unwrap_or(0.0)))
        .collect();
    let valid = format!("{{\"speed\": 1.3, \"points\": [{}]}}", points.join(", "));
    assert!(GroundPath::parse(&valid, Path::new("stop-go.json")).is_ok());
    let refused = refusals("path", 0xabad_1dea_0000_0005, 3000, valid.as_bytes(), valid.len(), TEXT, |bytes| {
        GroundPath::parse(&String::from_utf8_lossy(&bytes), Path::new("mutated.json")).is_err()
    });
    assert!(refused > 300, "mutations must often be refused: {refused} of 3000");
}

#[test]
fn constraint_files_never_panic() {
    let valid = "[[pin]]\njoint = \"RightHand\"\nframes = [100, 120]\nposition = [10.5, 92.0, -3.25]\nspace = \"root\"\nweight = 2\n\n[[pin]]\njoint = \"LeftFoot\"\nframes = [0, 0]\nposition = [0, 0, 0]\n";
    assert_eq!(constraints::parse(valid, Path::new("pins.toml")).unwrap().len(), 2);
    let refused = refusals("constraints", 0xc0ff_ee00_0000_0009, 3000, valid.as_bytes(), valid.len(), TEXT, |bytes| {
        constraints::parse(&String::from_utf8_lossy(&bytes), Path::new("mutated.toml")).is_err()
    });
    assert!(refused > 300, "mutations must often be refused: {refused} of 3000");
}

#[test]
fn search_indexes_never_panic() {
    use manifold_model::search::Index;
    let raw: Vec<f32> = (0..5 * 6).map(|i| (i as f32 * 0.37).sin()).collect();
    let mut index =
        Index::new(6, raw, vec![0, 0, 1, 1, 1], vec![0, 120, 0, 120, 240], vec!["a \"q\".bvh".into(), "b.bvh".into()]);
    index.window = 240;
    index.model = "cae.safetensors".into();
    let path = std::env::temp_dir().join(format!("manifold-loaders-index-{}.safetensors", std::process::id()));
    index.write(&path).unwrap();
    let valid = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(Index::parse(&valid, &path).unwrap(), index, "an index reads back as written");
    let refused = refusals("search index", 0x5eed_1dea_0000_0001, 3000, &valid, 500, &every_byte(), |bytes| {
        match Index::parse(&bytes, Path::new("mutated.safetensors")) {
            Ok(read) => {
                // Whatever is accepted is consistent: every window's file exists, a query runs.
                assert!(read.window_file.iter().all(|&f| (f as usize) < read.files.len()));
                read.nearest(&vec![0.0; read.dim], 3);
                false
            }
            Err(e) => {
                assert!(e.to_string().contains("mutated.safetensors"), "{e}");
                true
            }
        }
    });
    assert!(refused > 1500, "most mutations must be refused: {refused} of 3000");
}

#[test]
fn a_search_index_with_a_zero_std_is_refused_by_name() {
    use manifold_model::search::Index;
    let raw: Vec<f32> = (0..4 * 3).map(|i| (i as f32 * 0.61).cos()).collect();
    let mut index = Index::new(3, raw, vec![0, 0, 0, 0], vec![0, 120, 240, 360], vec!["a.bvh".into()]);
    index.window = 240;
    index.std[1] = 0.0;
    let path = std::env::temp_dir().join(format!("manifold-loaders-zero-std-{}.safetensors", std::process::id()));
    index.write(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    let error = Index::parse(&bytes, &path).unwrap_err().to_string();
    assert!(error.contains("the std of descriptor value 1 is 0") && error.contains("manifold index"), "{error}");
}
