//! The spinning LiDAR model: beam pattern, resolution, noise, dropouts, range.

/// Vertical beam pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BeamPattern {
    /// Velodyne HDL-64E-like: 64 beams, +2.0 to -8.33 deg in 1/3 deg steps (upper block) and
    /// -8.83 to -24.9 deg (lower block, about 0.52 deg steps).
    Hdl64,
    /// HDL-32E-like: 32 beams evenly from +10.67 to -30.67 deg.
    Hdl32,
    /// VLP-16-like: 16 beams evenly from +15 to -15 deg.
    Vlp16,
    /// Ouster OS1-64-like: 64 beams evenly from +16.6 to -16.6 deg (1024 or 2048 columns:
    /// 0.35 or 0.176 deg azimuth steps, set in [`LidarConfig::h_res_deg`]).
    Os1_64,
}

impl BeamPattern {
    /// Beam elevations (deg), top to bottom.
    pub fn elevations_deg(self) -> Vec<f32> {
        match self {
            BeamPattern::Hdl64 => {
                let upper = (0..32).map(|i| 2.0 - i as f32 / 3.0);
                let lower = (0..32).map(|i| -8.83 - i as f32 * (24.9 - 8.83) / 31.0);
                upper.chain(lower).collect()
            }
            BeamPattern::Hdl32 => (0..32)
                .map(|i| 10.67 - i as f32 * (10.67 + 30.67) / 31.0)
                .collect(),
            BeamPattern::Vlp16 => (0..16).map(|i| 15.0 - 2.0 * i as f32).collect(),
            BeamPattern::Os1_64 => (0..64).map(|i| 16.6 - i as f32 * 33.2 / 63.0).collect(),
        }
    }

    /// A short name (`hdl64`, `hdl32`, `vlp16`, `os1-64`).
    pub fn name(self) -> &'static str {
        match self {
            BeamPattern::Hdl64 => "hdl64",
            BeamPattern::Hdl32 => "hdl32",
            BeamPattern::Vlp16 => "vlp16",
            BeamPattern::Os1_64 => "os1-64",
        }
    }

    /// The pattern with the given [`name`](Self::name), if any.
    pub fn from_name(s: &str) -> Option<Self> {
        [
            BeamPattern::Hdl64,
            BeamPattern::Hdl32,
            BeamPattern::Vlp16,
            BeamPattern::Os1_64,
        ]
        .into_iter()
        .find(|p| p.name() == s)
    }
}

/// LiDAR settings. The defaults are an HDL-64E at 10 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LidarConfig {
    /// Vertical pattern.
    pub pattern: BeamPattern,
    /// Horizontal (azimuth) resolution (deg); the HDL-64E gives 0.08-0.35 depending on its
    /// spin rate, about 0.17 at 10 Hz.
    pub h_res_deg: f32,
    /// Scan rate (Hz); scans are `1 / rate` apart.
    pub rate_hz: f32,
    /// Standard deviation of the range noise (m).
    pub range_noise: f32,
    /// Fraction of returns dropped at random.
    pub dropout: f32,
    /// Maximum range (m).
    pub max_range: f32,
    /// Minimum range (m): returns closer than this are discarded.
    pub min_range: f32,
    /// Sensor height above the ground (m).
    pub mount_height: f32,
}

impl Default for LidarConfig {
    fn default() -> Self {
        LidarConfig {
            pattern: BeamPattern::Hdl64,
            h_res_deg: 0.17,
            rate_hz: 10.0,
            range_noise: 0.02,
            dropout: 0.03,
            max_range: 100.0,
            min_range: 1.0,
            mount_height: 1.8,
        }
    }
}

impl LidarConfig {
    /// Checks the settings, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.h_res_deg > 0.0 && self.h_res_deg <= 5.0) {
            return Err(format!(
                "horizontal resolution {} deg is not in (0, 5]",
                self.h_res_deg
            ));
        }
        if !(self.rate_hz > 0.0 && self.rate_hz <= 100.0) {
            return Err(format!("scan rate {} Hz is not in (0, 100]", self.rate_hz));
        }
        if !(self.range_noise >= 0.0 && self.range_noise < 1.0) {
            return Err(format!(
                "range noise {} m is not in [0, 1)",
                self.range_noise
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(format!("dropout {} is not in [0, 1)", self.dropout));
        }
        if !(self.max_range > self.min_range && self.min_range >= 0.0 && self.max_range <= 1000.0) {
            return Err(format!(
                "range limits {}..{} m are not 0 <= min < max <= 1000",
                self.min_range, self.max_range
            ));
        }
        if !(self.mount_height > 0.2 && self.mount_height < 10.0) {
            return Err(format!(
                "mount height {} m is not in (0.2, 10)",
                self.mount_height
            ));
        }
        Ok(())
    }
}
