//! Sensor geometry, coordinate orientation and the polarizer mosaic layout.
//!
//! Coordinates are top-left based after a reader applies its [`Orientation`]; the mosaic layout is always
//! stated in those top-left coordinates (flipping rows changes row parity). The default layout is the
//! E2P / Sony IMX250MZR one: row even = [90°, 45°], row odd = [135°, 0°]. See `conventions.md`.

use crate::error::{Error, Result};
use std::fmt;
use std::str::FromStr;

/// Width and height of the pixel array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SensorGeometry {
    /// Columns.
    pub width: u16,
    /// Rows.
    pub height: u16,
}

impl SensorGeometry {
    /// The DAVIS346 / PDAVIS array, 346 x 260.
    pub const DAVIS346: SensorGeometry = SensorGeometry {
        width: 346,
        height: 260,
    };

    /// Number of pixels.
    #[inline]
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Macro-pixel grid size, (⌊W/2⌋, ⌊H/2⌋).
    #[inline]
    pub fn macro_size(&self) -> (usize, usize) {
        (self.width as usize / 2, self.height as usize / 2)
    }

    /// True when (x, y) lies on the array.
    #[inline]
    pub fn contains(&self, x: i64, y: i64) -> bool {
        x >= 0 && y >= 0 && x < self.width as i64 && y < self.height as i64
    }
}

/// Mirroring applied to source coordinates to reach the top-left convention.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Orientation {
    /// `x ← W − 1 − x`.
    pub flip_x: bool,
    /// `y ← H − 1 − y` (bottom-left sources such as jAER).
    pub flip_y: bool,
}

impl Orientation {
    /// No flip.
    pub const IDENTITY: Orientation = Orientation {
        flip_x: false,
        flip_y: false,
    };

    /// Maps a source coordinate to top-left coordinates.
    #[inline]
    pub fn apply(&self, x: u16, y: u16, geometry: SensorGeometry) -> (u16, u16) {
        let x = if self.flip_x { geometry.width - 1 - x } else { x };
        let y = if self.flip_y { geometry.height - 1 - y } else { y };
        (x, y)
    }
}

impl FromStr for Orientation {
    type Err = Error;
    /// `none`, `x`, `y` or `xy`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "none" | "" => Ok(Orientation::IDENTITY),
            "x" => Ok(Orientation {
                flip_x: true,
                flip_y: false,
            }),
            "y" => Ok(Orientation {
                flip_x: false,
                flip_y: true,
            }),
            "xy" | "yx" => Ok(Orientation {
                flip_x: true,
                flip_y: true,
            }),
            _ => Err(Error::InvalidSetting(format!("flip '{s}': expected none, x, y or xy"))),
        }
    }
}

/// One of the four linear polarizer orientations of the PDAVIS mosaic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PolarizerAngle {
    /// 0°.
    Deg0,
    /// 45°.
    Deg45,
    /// 90°.
    Deg90,
    /// 135°.
    Deg135,
}

impl PolarizerAngle {
    /// All four, in channel order 0°, 45°, 90°, 135°.
    pub const ALL: [PolarizerAngle; 4] = [Self::Deg0, Self::Deg45, Self::Deg90, Self::Deg135];

    /// Angle in degrees.
    pub fn degrees(self) -> u16 {
        match self {
            Self::Deg0 => 0,
            Self::Deg45 => 45,
            Self::Deg90 => 90,
            Self::Deg135 => 135,
        }
    }

    /// Angle in radians.
    pub fn radians(self) -> f64 {
        (self.degrees() as f64).to_radians()
    }

    /// Channel index 0..4 in the order 0°, 45°, 90°, 135°.
    pub fn channel(self) -> usize {
        self.degrees() as usize / 45
    }

    /// Parses 0, 45, 90 or 135.
    pub fn from_degrees(d: u16) -> Option<Self> {
        match d {
            0 => Some(Self::Deg0),
            45 => Some(Self::Deg45),
            90 => Some(Self::Deg90),
            135 => Some(Self::Deg135),
            _ => None,
        }
    }
}

/// Which polarizer sits at each of the four parity cells of a 2x2 macro-pixel, or no polarizers at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MosaicLayout {
    /// A plain DAVIS: no polarizers.
    None,
    /// Angles at the cells, indexed `(y & 1) * 2 + (x & 1)`: [row even col even, row even col odd, row odd
    /// col even, row odd col odd], in top-left coordinates.
    Polarized([PolarizerAngle; 4]),
}

impl Default for MosaicLayout {
    fn default() -> Self {
        MosaicLayout::E2P
    }
}

impl MosaicLayout {
    /// E2P / Sony IMX250MZR: [[90, 45], [135, 0]].
    pub const E2P: MosaicLayout = MosaicLayout::Polarized([
        PolarizerAngle::Deg90,
        PolarizerAngle::Deg45,
        PolarizerAngle::Deg135,
        PolarizerAngle::Deg0,
    ]);

    /// jAER `PolarizationUtils` layout, expressed after the conversion to top-left rows of a 260-row sensor:
    /// [[135, 90], [0, 45]].
    pub const JAER_TOP_LEFT: MosaicLayout = MosaicLayout::Polarized([
        PolarizerAngle::Deg135,
        PolarizerAngle::Deg90,
        PolarizerAngle::Deg0,
        PolarizerAngle::Deg45,
    ]);

    /// `e2p/train/ERWV.py` ("v4" chip, DV frames): [[0, 135], [45, 90]].
    pub const ERWV: MosaicLayout = MosaicLayout::Polarized([
        PolarizerAngle::Deg0,
        PolarizerAngle::Deg135,
        PolarizerAngle::Deg45,
        PolarizerAngle::Deg90,
    ]);

    /// Polarizer at top-left pixel (x, y), or `None` for a plain sensor.
    #[inline]
    pub fn angle_at(&self, x: u16, y: u16) -> Option<PolarizerAngle> {
        match self {
            MosaicLayout::None => None,
            MosaicLayout::Polarized(a) => Some(a[((y & 1) * 2 + (x & 1)) as usize]),
        }
    }

    /// Parity cell (dx, dy) within each macro-pixel holding `angle`.
    pub fn offset_of(&self, angle: PolarizerAngle) -> Option<(usize, usize)> {
        match self {
            MosaicLayout::None => None,
            MosaicLayout::Polarized(a) => a.iter().position(|&b| b == angle).map(|i| (i & 1, i >> 1)),
        }
    }

    /// True for a valid polarized layout (each angle exactly once) or `None`.
    pub fn is_valid(&self) -> bool {
        match self {
            MosaicLayout::None => true,
            MosaicLayout::Polarized(a) => PolarizerAngle::ALL
                .iter()
                .all(|x| a.iter().filter(|&y| y == x).count() == 1),
        }
    }
}

impl fmt::Display for MosaicLayout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MosaicLayout::None => write!(f, "none"),
            MosaicLayout::Polarized(a) => write!(
                f,
                "{},{},{},{}",
                a[0].degrees(),
                a[1].degrees(),
                a[2].degrees(),
                a[3].degrees()
            ),
        }
    }
}

impl FromStr for MosaicLayout {
    type Err = Error;
    /// `e2p` (also `sony`, `default`), `jaer`, `erwv`, `none`, or four angles `a,b,c,d` for the cells
    /// [row even col even, row even col odd, row odd col even, row odd col odd].
    fn from_str(s: &str) -> Result<Self> {
        let layout = match s.trim().to_ascii_lowercase().as_str() {
            "e2p" | "sony" | "default" => MosaicLayout::E2P,
            "jaer" => MosaicLayout::JAER_TOP_LEFT,
            "erwv" => MosaicLayout::ERWV,
            "none" => MosaicLayout::None,
            other => {
                let parts: Vec<&str> = other.split(',').map(str::trim).collect();
                if parts.len() != 4 {
                    return Err(Error::InvalidSetting(format!(
                        "mosaic '{s}': expected e2p, jaer, erwv, none or four angles like 90,45,135,0"
                    )));
                }
                let mut a = [PolarizerAngle::Deg0; 4];
                for (slot, p) in a.iter_mut().zip(&parts) {
                    *slot = p
                        .parse::<u16>()
                        .ok()
                        .and_then(PolarizerAngle::from_degrees)
                        .ok_or_else(|| Error::InvalidSetting(format!("mosaic '{s}': '{p}' is not 0, 45, 90 or 135")))?;
                }
                MosaicLayout::Polarized(a)
            }
        };
        if !layout.is_valid() {
            return Err(Error::InvalidSetting(format!(
                "mosaic '{s}': each angle must appear exactly once"
            )));
        }
        Ok(layout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e2p_layout_matches_conventions() {
        let m = MosaicLayout::E2P;
        assert_eq!(m.angle_at(0, 0), Some(PolarizerAngle::Deg90));
        assert_eq!(m.angle_at(1, 0), Some(PolarizerAngle::Deg45));
        assert_eq!(m.angle_at(0, 1), Some(PolarizerAngle::Deg135));
        assert_eq!(m.angle_at(1, 1), Some(PolarizerAngle::Deg0));
        assert_eq!(m.offset_of(PolarizerAngle::Deg0), Some((1, 1)));
        assert_eq!(m.offset_of(PolarizerAngle::Deg45), Some((1, 0)));
    }

    #[test]
    fn jaer_layout_is_its_bottom_left_table_after_row_flip() {
        // jAER (bottom-left, y up): (x even, y even)=0, (x odd, y even)=45, (x even, y odd)=135, (x odd, y odd)=90.
        let g = SensorGeometry::DAVIS346;
        let jaer = |x: u16, y_up: u16| match (x & 1, y_up & 1) {
            (0, 0) => 0,
            (1, 0) => 45,
            (0, 1) => 135,
            _ => 90,
        };
        for y_up in 0..4u16 {
            for x in 0..4u16 {
                let row = g.height - 1 - y_up;
                assert_eq!(
                    MosaicLayout::JAER_TOP_LEFT.angle_at(x, row).unwrap().degrees(),
                    jaer(x, y_up)
                );
            }
        }
    }

    #[test]
    fn parse_and_display_round_trip() {
        for s in ["e2p", "jaer", "erwv", "none", "0,45,90,135"] {
            let m: MosaicLayout = s.parse().unwrap();
            let again: MosaicLayout = m.to_string().parse().unwrap();
            assert_eq!(m, again);
        }
        assert!("0,0,90,135".parse::<MosaicLayout>().is_err());
        assert!("0,45,90".parse::<MosaicLayout>().is_err());
        assert!("0,45,90,136".parse::<MosaicLayout>().is_err());
    }

    #[test]
    fn orientation_flips() {
        let g = SensorGeometry::DAVIS346;
        let o: Orientation = "xy".parse().unwrap();
        assert_eq!(o.apply(0, 0, g), (345, 259));
        assert_eq!(Orientation::IDENTITY.apply(3, 4, g), (3, 4));
    }
}
