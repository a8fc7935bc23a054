//! Which USB device a serial port is, from sysfs: so a board that comes back under another
//! name (`/dev/ttyACM0` → `/dev/ttyACM1` after a re-plug) is found again by its USB serial
//! number, as `/dev/serial/by-id` would find it, without libudev.
//!
//! Linux links `/sys/class/tty/<name>/device` to the USB interface (CDC-ACM) or to the
//! port of a USB-serial converter below it; the USB device directory above holds
//! `idVendor` and `serial`. Elsewhere, or for a pseudo-terminal, there is no serial number
//! and only the path is tried again.

use std::path::{Path, PathBuf};

/// Where sysfs is mounted.
pub const SYS_ROOT: &str = "/sys";

/// Levels above a tty's `device` link searched for the USB device directory.
const MAX_LEVELS_UP: usize = 4;

/// The USB serial number of the device behind the tty at `path` (a link such as
/// `/dev/serial/by-id/…` is followed), or `None` when the system does not say (a
/// pseudo-terminal, a board without one, not Linux).
pub fn usb_serial_number(path: &Path, sys_root: &Path) -> Option<String> {
    let real = std::fs::canonicalize(path).ok()?;
    let name = real.file_name()?;
    serial_of_tty(&sys_root.join("class/tty").join(name))
}

/// The tty under `dev_root` (normally `/dev`) whose USB device has serial number
/// `serial`, if exactly one has.
pub fn find_by_usb_serial(serial: &str, sys_root: &Path, dev_root: &Path) -> Option<PathBuf> {
    let entries = std::fs::read_dir(sys_root.join("class/tty")).ok()?;
    let mut found = entries
        .filter_map(Result::ok)
        .filter(|e| serial_of_tty(&e.path()).as_deref() == Some(serial))
        .map(|e| dev_root.join(e.file_name()));
    let first = found.next()?;
    found.next().is_none().then_some(first)
}

/// The `serial` of the USB device above a `/sys/class/tty/<name>` entry.
fn serial_of_tty(tty: &Path) -> Option<String> {
    let mut dir = std::fs::canonicalize(tty.join("device")).ok()?;
    for _ in 0..=MAX_LEVELS_UP {
        if dir.join("idVendor").is_file() {
            let text = std::fs::read_to_string(dir.join("serial")).ok()?;
            let serial = text.trim();
            return (!serial.is_empty()).then(|| serial.to_string());
        }
        dir = dir.parent()?.to_path_buf();
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::symlink;

    /// A sysfs tree with a CDC-ACM board (`ttyACM1`, serial `WT-0042`), a USB-serial
    /// converter (`ttyUSB0`, serial `FT-7`, one level deeper) and a tty with no USB device.
    fn fake_sys(root: &Path) {
        let usb = root.join("devices/pci0000:00/usb1");
        for (dev, serial) in [("1-2", "WT-0042\n"), ("1-3", "FT-7")] {
            std::fs::create_dir_all(usb.join(dev)).unwrap();
            std::fs::write(usb.join(dev).join("idVendor"), "2e8a\n").unwrap();
            std::fs::write(usb.join(dev).join("serial"), serial).unwrap();
        }
        std::fs::create_dir_all(usb.join("1-2/1-2:1.0")).unwrap();
        std::fs::create_dir_all(usb.join("1-3/1-3:1.0/ttyUSB0")).unwrap();
        std::fs::create_dir_all(root.join("devices/virtual/tty/ttyS0")).unwrap();
        let class = root.join("class/tty");
        for (name, target) in [
            ("ttyACM1", usb.join("1-2/1-2:1.0")),
            ("ttyUSB0", usb.join("1-3/1-3:1.0/ttyUSB0")),
            ("ttyS0", root.join("devices/virtual/tty/ttyS0")),
        ] {
            std::fs::create_dir_all(class.join(name)).unwrap();
            symlink(target, class.join(name).join("device")).unwrap();
        }
    }

    #[test]
    fn finds_a_board_by_its_usb_serial_number() {
        let dir = tempfile::tempdir().unwrap();
        let sys = dir.path().join("sys");
        fake_sys(&sys);
        let dev = dir.path().join("dev");
        std::fs::create_dir_all(&dev).unwrap();
        std::fs::write(dev.join("ttyACM1"), "").unwrap();
        // A by-id style link resolves to the tty's name.
        symlink(dev.join("ttyACM1"), dir.path().join("by-id-board")).unwrap();
        assert_eq!(
            usb_serial_number(&dir.path().join("by-id-board"), &sys).as_deref(),
            Some("WT-0042")
        );
        assert_eq!(
            find_by_usb_serial("WT-0042", &sys, &dev),
            Some(dev.join("ttyACM1"))
        );
        assert_eq!(
            find_by_usb_serial("FT-7", &sys, &dev),
            Some(dev.join("ttyUSB0"))
        );
        assert_eq!(find_by_usb_serial("nope", &sys, &dev), None);
        // No USB device above it, no such file, no sysfs: no serial number.
        std::fs::write(dev.join("ttyS0"), "").unwrap();
        assert_eq!(usb_serial_number(&dev.join("ttyS0"), &sys), None);
        assert_eq!(usb_serial_number(&dev.join("ttyACM9"), &sys), None);
        assert_eq!(
            usb_serial_number(&dev.join("ttyACM1"), &dir.path().join("x")),
            None
        );
    }

    #[test]
    fn two_devices_with_one_serial_number_match_neither() {
        let dir = tempfile::tempdir().unwrap();
        let sys = dir.path().join("sys");
        fake_sys(&sys);
        std::fs::write(sys.join("devices/pci0000:00/usb1/1-3/serial"), "WT-0042").unwrap();
        assert_eq!(find_by_usb_serial("WT-0042", &sys, Path::new("/dev")), None);
    }
}
