//! The vehicle classes and the real-world ranges each one draws its proportions from.

use std::fmt;

/// A vehicle class of the family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum VehicleClass {
    /// Three-box saloon: hood, cabin, trunk.
    Sedan,
    /// Short two-box car with a sloped hatch.
    Hatchback,
    /// Estate: long roof down to a near-vertical tailgate.
    Wagon,
    /// Sport utility vehicle: tall, boxy, high ground clearance.
    Suv,
    /// Pickup: cab in front, open bed behind.
    Pickup,
    /// Van: one tall box from a short nose to the rear.
    Van,
    /// Low two-door coupe with a long hood and a fastback.
    SportsCar,
    /// Small box truck: tall cargo box behind a short cab.
    SmallTruck,
}

impl VehicleClass {
    /// Every class, in a fixed order.
    pub const ALL: [VehicleClass; 8] = [
        VehicleClass::Sedan,
        VehicleClass::Hatchback,
        VehicleClass::Wagon,
        VehicleClass::Suv,
        VehicleClass::Pickup,
        VehicleClass::Van,
        VehicleClass::SportsCar,
        VehicleClass::SmallTruck,
    ];

    /// A short lower-case name (`sedan`, `small_truck`, ...), as written in logs.
    pub fn name(self) -> &'static str {
        match self {
            VehicleClass::Sedan => "sedan",
            VehicleClass::Hatchback => "hatchback",
            VehicleClass::Wagon => "wagon",
            VehicleClass::Suv => "suv",
            VehicleClass::Pickup => "pickup",
            VehicleClass::Van => "van",
            VehicleClass::SportsCar => "sports_car",
            VehicleClass::SmallTruck => "small_truck",
        }
    }

    /// The class with the given [`name`](Self::name), if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }

    /// Relative frequency of the class in the family (sums to 1 over [`ALL`](Self::ALL)).
    pub(crate) fn weight(self) -> f32 {
        match self {
            VehicleClass::Sedan => 0.20,
            VehicleClass::Hatchback => 0.15,
            VehicleClass::Wagon => 0.10,
            VehicleClass::Suv => 0.20,
            VehicleClass::Pickup => 0.10,
            VehicleClass::Van => 0.10,
            VehicleClass::SportsCar => 0.07,
            VehicleClass::SmallTruck => 0.08,
        }
    }

    /// The ranges this class draws from.
    pub(crate) fn spec(self) -> ClassSpec {
        use VehicleClass::*;
        // Cabin stations are fractions of the length measured from the front bumper:
        // windshield base, roof front, roof rear, rear-window base.
        match self {
            Sedan => ClassSpec {
                length: (4.3, 5.1),
                width: (1.72, 1.92),
                height: (1.38, 1.55),
                wheel_radius: (0.30, 0.34),
                clearance: (0.13, 0.18),
                belt: (0.58, 0.64),
                stations: [0.31, 0.46, 0.70, 0.82],
                overhang: (0.19, 0.22),
                nose: (0.10, 0.20),
                tail: (0.05, 0.12),
                roof_box: 0.2,
            },
            Hatchback => ClassSpec {
                length: (3.6, 4.4),
                width: (1.62, 1.80),
                height: (1.40, 1.58),
                wheel_radius: (0.29, 0.32),
                clearance: (0.13, 0.17),
                belt: (0.58, 0.63),
                stations: [0.28, 0.45, 0.86, 0.97],
                overhang: (0.17, 0.20),
                nose: (0.10, 0.18),
                tail: (0.03, 0.08),
                roof_box: 0.2,
            },
            Wagon => ClassSpec {
                length: (4.5, 5.0),
                width: (1.75, 1.90),
                height: (1.45, 1.60),
                wheel_radius: (0.31, 0.34),
                clearance: (0.14, 0.18),
                belt: (0.57, 0.62),
                stations: [0.30, 0.45, 0.95, 0.985],
                overhang: (0.19, 0.22),
                nose: (0.10, 0.18),
                tail: (0.02, 0.05),
                roof_box: 0.3,
            },
            Suv => ClassSpec {
                length: (4.3, 5.2),
                width: (1.80, 2.05),
                height: (1.62, 1.95),
                wheel_radius: (0.35, 0.40),
                clearance: (0.19, 0.25),
                belt: (0.56, 0.62),
                stations: [0.25, 0.38, 0.93, 0.97],
                overhang: (0.17, 0.21),
                nose: (0.06, 0.12),
                tail: (0.02, 0.05),
                roof_box: 0.3,
            },
            Pickup => ClassSpec {
                length: (5.0, 6.2),
                width: (1.85, 2.10),
                height: (1.75, 2.00),
                wheel_radius: (0.37, 0.42),
                clearance: (0.22, 0.28),
                belt: (0.58, 0.63),
                stations: [0.26, 0.38, 0.57, 0.59],
                overhang: (0.15, 0.19),
                nose: (0.04, 0.10),
                tail: (0.0, 0.02),
                roof_box: 0.0,
            },
            Van => ClassSpec {
                length: (4.8, 6.0),
                width: (1.90, 2.10),
                height: (1.90, 2.60),
                wheel_radius: (0.32, 0.37),
                clearance: (0.16, 0.21),
                belt: (0.40, 0.48),
                stations: [0.06, 0.22, 0.985, 0.995],
                overhang: (0.14, 0.18),
                nose: (0.04, 0.08),
                tail: (0.0, 0.02),
                roof_box: 0.0,
            },
            SportsCar => ClassSpec {
                length: (4.0, 4.7),
                width: (1.80, 2.00),
                height: (1.20, 1.35),
                wheel_radius: (0.31, 0.34),
                clearance: (0.10, 0.13),
                belt: (0.60, 0.64),
                stations: [0.38, 0.55, 0.70, 0.94],
                overhang: (0.17, 0.20),
                nose: (0.16, 0.26),
                tail: (0.04, 0.10),
                roof_box: 0.0,
            },
            SmallTruck => ClassSpec {
                length: (5.5, 6.5),
                width: (1.95, 2.20),
                height: (2.20, 2.60),
                wheel_radius: (0.38, 0.43),
                clearance: (0.24, 0.30),
                belt: (0.42, 0.46),
                stations: [0.02, 0.07, 0.25, 0.26],
                overhang: (0.14, 0.17),
                nose: (0.02, 0.05),
                tail: (0.0, 0.01),
                roof_box: 0.0,
            },
        }
    }
}

impl fmt::Display for VehicleClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The ranges one class draws from (metres unless said).
#[derive(Debug, Clone, Copy)]
pub(crate) struct ClassSpec {
    pub length: (f32, f32),
    pub width: (f32, f32),
    pub height: (f32, f32),
    pub wheel_radius: (f32, f32),
    pub clearance: (f32, f32),
    /// Belt line (top of the lower body) as a fraction of the height.
    pub belt: (f32, f32),
    /// Cabin stations as fractions of the length from the front (each jittered by +-0.02).
    pub stations: [f32; 4],
    /// Axle overhang as a fraction of the length (front; the rear takes 1.1x).
    pub overhang: (f32, f32),
    /// Hood-nose slope run as a fraction of the length.
    pub nose: (f32, f32),
    /// Tail slope run as a fraction of the length.
    pub tail: (f32, f32),
    /// Probability of a roof box.
    pub roof_box: f32,
}
