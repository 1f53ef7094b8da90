//! The body types of the outside vehicles: one table of their names, how often each is drawn
//! and the real-world ranges it draws from.

use std::fmt;

/// How the profile ends behind the roof.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Rear {
    /// A rear window down to a trunk deck: deck front station (fraction of the length from the
    /// front) and the deck's height above the belt line (m).
    Notch {
        deck_station: (f32, f32),
        deck_rise: (f32, f32),
    },
    /// A hatch or tailgate from the roof down to the tail: the tail's top height (fraction of
    /// the height) and how far ahead of the rear face it sits (fraction of the length).
    Hatch {
        tail_z: (f32, f32),
        tail_x: (f32, f32),
    },
    /// The roof ends at a vertical rear.
    Box,
    /// A cab back (station, fraction of the length) and an open bed whose rails stand at a
    /// fraction of the height.
    Bed {
        cab_back: (f32, f32),
        rail_z: (f32, f32),
    },
}

/// The ranges one body type draws from (metres unless said).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BodySpec {
    pub length: (f32, f32),
    pub width: (f32, f32),
    pub height: (f32, f32),
    pub wheel_radius: (f32, f32),
    pub clearance: (f32, f32),
    /// Front and rear axle overhangs as fractions of the length.
    pub overhang_front: (f32, f32),
    pub overhang_rear: (f32, f32),
    /// Hood leading edge and cowl (windshield base) heights as fractions of the height.
    pub hood_front: (f32, f32),
    pub cowl: (f32, f32),
    /// Stations from the front as fractions of the length: windshield base, roof front, roof rear.
    pub windshield: (f32, f32),
    pub roof_front: (f32, f32),
    pub roof_rear: (f32, f32),
    /// How much narrower (per side, m) the greenhouse is at the roof than the body.
    pub tumblehome: (f32, f32),
    pub rear: Rear,
}

/// A body type of the outside vehicles: its name, how often it is drawn and the real-world
/// ranges it draws from, one row of [`BodyType::ALL`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyType {
    /// A short lower-case name (`sedan`, `minivan`, ...), as written in logs.
    pub name: &'static str,
    /// Relative frequency (sums to 1 over [`ALL`](Self::ALL)).
    pub(crate) weight: f32,
    /// The ranges this body type draws from.
    pub(crate) spec: BodySpec,
}

impl BodyType {
    /// Every body type, in a fixed order (the order of the draws).
    pub const ALL: [BodyType; 8] = [
        BodyType::new("sedan", 0.18, SEDAN),
        BodyType::new("hatchback", 0.15, HATCHBACK),
        BodyType::new("wagon", 0.10, WAGON),
        BodyType::new("suv", 0.18, SUV),
        BodyType::new("pickup", 0.10, PICKUP),
        BodyType::new("van", 0.09, VAN),
        BodyType::new("coupe", 0.08, COUPE),
        BodyType::new("minivan", 0.12, MINIVAN),
    ];

    const fn new(name: &'static str, weight: f32, spec: BodySpec) -> Self {
        Self { name, weight, spec }
    }
}

/// Three-box saloon: hood, greenhouse, notchback trunk.
const SEDAN: BodySpec = BodySpec {
    length: (4.4, 5.1),
    width: (1.75, 1.90),
    height: (1.38, 1.52),
    wheel_radius: (0.30, 0.34),
    clearance: (0.13, 0.17),
    overhang_front: (0.18, 0.21),
    overhang_rear: (0.21, 0.25),
    hood_front: (0.50, 0.56),
    cowl: (0.64, 0.69),
    windshield: (0.29, 0.34),
    roof_front: (0.44, 0.49),
    roof_rear: (0.68, 0.73),
    tumblehome: (0.11, 0.17),
    rear: Rear::Notch {
        deck_station: (0.81, 0.85),
        deck_rise: (0.0, 0.05),
    },
};

/// Short two-box car with a steep hatch.
const HATCHBACK: BodySpec = BodySpec {
    length: (3.7, 4.4),
    width: (1.65, 1.82),
    height: (1.42, 1.55),
    wheel_radius: (0.29, 0.32),
    clearance: (0.13, 0.16),
    overhang_front: (0.18, 0.21),
    overhang_rear: (0.15, 0.19),
    hood_front: (0.50, 0.55),
    cowl: (0.62, 0.67),
    windshield: (0.27, 0.31),
    roof_front: (0.42, 0.47),
    roof_rear: (0.82, 0.87),
    tumblehome: (0.10, 0.15),
    rear: Rear::Hatch {
        tail_z: (0.62, 0.70),
        tail_x: (0.01, 0.03),
    },
};

/// Estate: the roof runs almost to the tail, near-vertical tailgate.
const WAGON: BodySpec = BodySpec {
    length: (4.5, 5.0),
    width: (1.78, 1.90),
    height: (1.45, 1.56),
    wheel_radius: (0.31, 0.34),
    clearance: (0.14, 0.17),
    overhang_front: (0.18, 0.21),
    overhang_rear: (0.21, 0.24),
    hood_front: (0.50, 0.55),
    cowl: (0.63, 0.67),
    windshield: (0.29, 0.33),
    roof_front: (0.43, 0.47),
    roof_rear: (0.91, 0.95),
    tumblehome: (0.09, 0.14),
    rear: Rear::Hatch {
        tail_z: (0.60, 0.66),
        tail_x: (0.005, 0.015),
    },
};

/// Sport utility vehicle: tall, high hood, high ground clearance.
const SUV: BodySpec = BodySpec {
    length: (4.4, 5.0),
    width: (1.82, 2.02),
    height: (1.65, 1.85),
    wheel_radius: (0.35, 0.39),
    clearance: (0.19, 0.23),
    overhang_front: (0.17, 0.20),
    overhang_rear: (0.19, 0.23),
    hood_front: (0.55, 0.60),
    cowl: (0.62, 0.66),
    windshield: (0.25, 0.29),
    roof_front: (0.37, 0.41),
    roof_rear: (0.90, 0.94),
    tumblehome: (0.08, 0.13),
    rear: Rear::Hatch {
        tail_z: (0.58, 0.64),
        tail_x: (0.005, 0.02),
    },
};

/// Pickup: cab in front, an open bed behind.
const PICKUP: BodySpec = BodySpec {
    length: (5.0, 5.6),
    width: (1.85, 2.05),
    height: (1.75, 1.95),
    wheel_radius: (0.37, 0.41),
    clearance: (0.21, 0.26),
    overhang_front: (0.16, 0.19),
    overhang_rear: (0.20, 0.24),
    hood_front: (0.56, 0.62),
    cowl: (0.62, 0.66),
    windshield: (0.26, 0.30),
    roof_front: (0.36, 0.40),
    roof_rear: (0.52, 0.55),
    tumblehome: (0.07, 0.11),
    rear: Rear::Bed {
        cab_back: (0.56, 0.59),
        rail_z: (0.60, 0.65),
    },
};

/// Panel van: one tall box behind a very short nose.
const VAN: BodySpec = BodySpec {
    length: (4.8, 5.6),
    width: (1.90, 2.08),
    height: (1.90, 2.10),
    wheel_radius: (0.32, 0.36),
    clearance: (0.16, 0.20),
    overhang_front: (0.15, 0.18),
    overhang_rear: (0.17, 0.21),
    hood_front: (0.42, 0.47),
    cowl: (0.50, 0.54),
    windshield: (0.09, 0.13),
    roof_front: (0.19, 0.24),
    roof_rear: (0.97, 0.985),
    tumblehome: (0.04, 0.08),
    rear: Rear::Box,
};

/// Low coupe with a long hood and a fastback.
const COUPE: BodySpec = BodySpec {
    length: (4.2, 4.8),
    width: (1.78, 1.95),
    height: (1.30, 1.40),
    wheel_radius: (0.31, 0.34),
    clearance: (0.11, 0.14),
    overhang_front: (0.18, 0.21),
    overhang_rear: (0.19, 0.23),
    hood_front: (0.46, 0.52),
    cowl: (0.64, 0.70),
    windshield: (0.36, 0.41),
    roof_front: (0.51, 0.56),
    roof_rear: (0.64, 0.69),
    tumblehome: (0.12, 0.18),
    rear: Rear::Notch {
        deck_station: (0.88, 0.92),
        deck_rise: (0.0, 0.04),
    },
};

/// One-and-a-half box people carrier: short hood, long raked windshield.
const MINIVAN: BodySpec = BodySpec {
    length: (4.6, 5.2),
    width: (1.85, 2.00),
    height: (1.68, 1.80),
    wheel_radius: (0.32, 0.35),
    clearance: (0.15, 0.18),
    overhang_front: (0.17, 0.20),
    overhang_rear: (0.19, 0.23),
    hood_front: (0.47, 0.52),
    cowl: (0.56, 0.60),
    windshield: (0.17, 0.21),
    roof_front: (0.33, 0.37),
    roof_rear: (0.94, 0.97),
    tumblehome: (0.07, 0.12),
    rear: Rear::Hatch {
        tail_z: (0.55, 0.62),
        tail_x: (0.005, 0.015),
    },
};

impl fmt::Display for BodyType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name)
    }
}
