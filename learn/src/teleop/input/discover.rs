//! Finding the SpaceMouse among the input devices, by USB vendor and product id in sysfs.
//!
//! Each `/sys/class/input/eventN` links to its input device, whose `id/vendor`, `id/product`
//! (hex) and `name` say what it is; the node to open is `/dev/input/eventN`. Both roots are
//! parameters ([`super::InputOptions`]) so a test can lay out a fake tree.
//!
//! Which devices count follows spacenavd's `match_usbdev` (spacenavd src/dev.c lines 374-426):
//! any 3Dconnexion id (0x256f) except the mice and keyboards it lists as not 6-DoF
//! ([`NOT_SPACEMICE`], src/dev.c lines 91-106) and the CadMouse of a universal receiver
//! (lines 403-408), the Logitech-era (0x046d) products of its table ([`LOGITECH_ERA`],
//! src/dev.c lines 64-75), and any device whose name contains "3Dconnexion".

use std::path::{Path, PathBuf};

use super::InputError;

/// 3Dconnexion's own USB vendor id.
pub const VENDOR_3DCONNEXION: u16 = 0x256f;
/// Logitech's vendor id, which 3Dconnexion's devices used until about 2011.
pub const VENDOR_LOGITECH: u16 = 0x046d;
/// The 3Dconnexion products sold under Logitech's vendor id (spacenavd src/dev.c lines 64-75).
pub const LOGITECH_ERA: &[(u16, &str)] = &[
    (0xc603, "SpaceMouse Plus XT"),
    (0xc605, "CadMan"),
    (0xc606, "SpaceMouse Classic"),
    (0xc621, "SpaceBall 5000"),
    (0xc623, "SpaceTraveller"),
    (0xc625, "SpacePilot"),
    (0xc626, "SpaceNavigator"),
    (0xc627, "SpaceExplorer"),
    (0xc628, "SpaceNavigator for Notebooks"),
    (0xc629, "SpacePilot Pro"),
    (0xc62b, "SpaceMouse Pro"),
    (0xc640, "NuLOOQ"),
];
/// 3Dconnexion products that are not 6-DoF devices (spacenavd src/dev.c lines 91-106).
pub const NOT_SPACEMICE: &[u16] = &[
    0xc650, 0xc651, 0xc654, 0xc655, 0xc656, 0xc657, 0xc658, 0xc664, 0xc668, 0xc665, 0xc62c, 0xc641,
];

/// One `eventN` entry of sysfs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventDevice {
    /// The node to open, e.g. `/dev/input/event5`.
    pub node: PathBuf,
    /// The kernel's name of the device, "" if sysfs has none.
    pub name: String,
    pub vendor: Option<u16>,
    pub product: Option<u16>,
    /// Whether `capabilities/abs` or `capabilities/rel` has all six axes (None: not readable).
    pub six_axes: Option<bool>,
}

impl EventDevice {
    /// Whether this is a 3Dconnexion 6-DoF device (spacenavd's rule, see the module doc).
    pub fn is_spacemouse(&self) -> bool {
        match (self.vendor, self.product) {
            (Some(VENDOR_3DCONNEXION), Some(p)) => {
                !NOT_SPACEMICE.contains(&p)
                    && !(p == 0xc652 && self.name.contains("Universal Receiver Mouse"))
            }
            (Some(VENDOR_LOGITECH), Some(p)) if LOGITECH_ERA.iter().any(|&(id, _)| id == p) => true,
            _ => self.name.contains("3Dconnexion"),
        }
    }
}

impl std::fmt::Display for EventDevice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let id = |x: Option<u16>| x.map_or("????".to_string(), |v| format!("{v:04x}"));
        write!(
            f,
            "{} \"{}\" [{}:{}]",
            self.node.display(),
            self.name,
            id(self.vendor),
            id(self.product)
        )
    }
}

/// Every `eventN` under `sysfs_input` (e.g. `/sys/class/input`), in event number order, with
/// nodes under `dev_input` (e.g. `/dev/input`).
pub fn scan(sysfs_input: &Path, dev_input: &Path) -> std::io::Result<Vec<EventDevice>> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(sysfs_input)? {
        let entry = entry?;
        let file_name = entry.file_name();
        let Some(name) = file_name.to_str() else {
            continue;
        };
        let Some(number) = name
            .strip_prefix("event")
            .and_then(|n| n.parse::<u32>().ok())
        else {
            continue;
        };
        let device = entry.path().join("device");
        let read = |rel: &str| std::fs::read_to_string(device.join(rel)).ok();
        let hex = |rel: &str| read(rel).and_then(|s| u16::from_str_radix(s.trim(), 16).ok());
        let six_axes = [read("capabilities/abs"), read("capabilities/rel")]
            .into_iter()
            .flatten()
            .map(|bits| has_six_axes(&bits))
            .reduce(|a, b| a || b);
        found.push((
            number,
            EventDevice {
                node: dev_input.join(name),
                name: read("name")
                    .map(|s| s.trim().to_string())
                    .unwrap_or_default(),
                vendor: hex("id/vendor"),
                product: hex("id/product"),
                six_axes,
            },
        ));
    }
    found.sort_by_key(|(n, _)| *n);
    Ok(found.into_iter().map(|(_, d)| d).collect())
}

/// Whether a sysfs capability bitmask (hex words, most significant first) has bits 0..=5.
fn has_six_axes(bits: &str) -> bool {
    let low = bits
        .split_whitespace()
        .last()
        .and_then(|w| u64::from_str_radix(w, 16).ok());
    low.is_some_and(|w| w & 0x3f == 0x3f)
}

/// The SpaceMouse to open: the first matching device that has six axes (a receiver may also
/// list axis-less nodes), else the first matching one; an error listing what was found if none.
pub fn find_spacemouse(sysfs_input: &Path, dev_input: &Path) -> Result<EventDevice, InputError> {
    let all = scan(sysfs_input, dev_input).map_err(|e| InputError::NotFound {
        sysfs: sysfs_input.to_path_buf(),
        found: format!("cannot list it ({e})"),
    })?;
    let mice: Vec<&EventDevice> = all.iter().filter(|d| d.is_spacemouse()).collect();
    let best = mice
        .iter()
        .find(|d| d.six_axes != Some(false))
        .or(mice.first());
    if let Some(d) = best {
        return Ok((*d).clone());
    }
    let found = if all.is_empty() {
        "no event devices at all".to_string()
    } else {
        all.iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    Err(InputError::NotFound {
        sysfs: sysfs_input.to_path_buf(),
        found,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Lays out `eventN/device/{name,id/vendor,id/product,capabilities/abs}` under `root`.
    pub(crate) fn fake(root: &Path, n: u32, name: &str, vendor: u16, product: u16, abs: &str) {
        let dev = root.join(format!("event{n}")).join("device");
        std::fs::create_dir_all(dev.join("id")).unwrap();
        std::fs::create_dir_all(dev.join("capabilities")).unwrap();
        std::fs::write(dev.join("name"), format!("{name}\n")).unwrap();
        std::fs::write(dev.join("id/vendor"), format!("{vendor:04x}\n")).unwrap();
        std::fs::write(dev.join("id/product"), format!("{product:04x}\n")).unwrap();
        std::fs::write(dev.join("capabilities/abs"), format!("{abs}\n")).unwrap();
    }

    #[test]
    fn finds_the_spacemouse_and_skips_cadmice_and_axisless_nodes() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        fake(root, 0, "AT Translated Set 2 keyboard", 0x0001, 0x0001, "0");
        fake(root, 3, "3Dconnexion CadMouse", 0x256f, 0xc650, "0");
        fake(
            root,
            12,
            "3Dconnexion Universal Receiver",
            0x256f,
            0xc652,
            "0",
        );
        fake(
            root,
            13,
            "3Dconnexion Universal Receiver",
            0x256f,
            0xc652,
            "3f",
        );
        std::fs::create_dir_all(root.join("input7")).unwrap(); // not an event node
        let d = find_spacemouse(root, Path::new("/dev/input")).unwrap();
        assert_eq!(d.node, PathBuf::from("/dev/input/event13"));
        assert_eq!(
            (d.vendor, d.product, d.six_axes),
            (Some(0x256f), Some(0xc652), Some(true))
        );
        let all = scan(root, Path::new("/dev/input")).unwrap();
        let numbers: Vec<_> = all.iter().map(|d| d.node.display().to_string()).collect();
        assert_eq!(
            numbers,
            [
                "/dev/input/event0",
                "/dev/input/event3",
                "/dev/input/event12",
                "/dev/input/event13"
            ]
        );
    }

    #[test]
    fn logitech_era_devices_match_by_product_and_others_by_name() {
        let dev = |vendor, product, name: &str| EventDevice {
            node: PathBuf::from("/dev/input/event1"),
            name: name.to_string(),
            vendor: Some(vendor),
            product: Some(product),
            six_axes: None,
        };
        assert!(dev(0x046d, 0xc626, "3Dconnexion SpaceNavigator").is_spacemouse());
        assert!(!dev(0x046d, 0xc52b, "Logitech USB Receiver").is_spacemouse());
        assert!(dev(0x1234, 0x0001, "3Dconnexion KMJ Emulator").is_spacemouse());
        assert!(dev(0x256f, 0xc635, "3Dconnexion SpaceMouse Compact").is_spacemouse());
        assert!(!dev(0x256f, 0xc652, "3Dconnexion Universal Receiver Mouse").is_spacemouse());
        assert!(has_six_axes("30000 0 3f") && !has_six_axes("7") && !has_six_axes(""));
    }

    #[test]
    fn nothing_found_lists_the_devices_and_points_at_the_docs() {
        let dir = tempfile::tempdir().unwrap();
        fake(dir.path(), 2, "Logitech USB Receiver", 0x046d, 0xc52b, "0");
        let err = find_spacemouse(dir.path(), Path::new("/dev/input")).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("/dev/input/event2 \"Logitech USB Receiver\" [046d:c52b]"),
            "{text}"
        );
        assert!(
            text.contains("--device") && text.contains("docs/teleop.md"),
            "{text}"
        );
        let empty = tempfile::tempdir().unwrap();
        let text = find_spacemouse(empty.path(), Path::new("/dev/input"))
            .unwrap_err()
            .to_string();
        assert!(text.contains("no event devices at all"), "{text}");
        let text = find_spacemouse(&empty.path().join("missing"), Path::new("/dev/input"))
            .unwrap_err()
            .to_string();
        assert!(text.contains("cannot list it"), "{text}");
    }
}
