//! A reader that turns the fuzzer's bytes into typed values. Reads past the
//! end give zeros, so every input is a valid program. Floats are biased
//! towards the values that break numeric code (NaN, infinities, huge, tiny,
//! subnormal, signed zero) and towards plausible physical magnitudes, so
//! both the edges and the interior are reached.

/// Values a float read picks from by index (tag byte 0..SPECIAL.len()).
pub const SPECIAL_F64: [f64; 20] = [
    0.0,
    -0.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    f64::MIN,
    f64::MIN_POSITIVE,
    -f64::MIN_POSITIVE,
    f64::EPSILON,
    5e-324,
    1e300,
    -1e300,
    1e-300,
    1.0,
    -1.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::PI,
    1e9,
];

#[derive(Debug, Clone)]
pub struct Input<'a> {
    data: &'a [u8],
}

impl<'a> Input<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data }
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Up to `n` bytes (fewer at the end).
    pub fn bytes(&mut self, n: usize) -> &'a [u8] {
        let n = n.min(self.data.len());
        let (head, tail) = self.data.split_at(n);
        self.data = tail;
        head
    }

    /// Everything not read yet.
    pub fn rest(&mut self) -> &'a [u8] {
        self.bytes(self.data.len())
    }

    fn array<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let b = self.bytes(N);
        out[..b.len()].copy_from_slice(b);
        out
    }

    pub fn u8(&mut self) -> u8 {
        self.array::<1>()[0]
    }

    pub fn bool(&mut self) -> bool {
        self.u8() & 1 != 0
    }

    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.array())
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.array())
    }

    pub fn i64(&mut self) -> i64 {
        i64::from_le_bytes(self.array())
    }

    /// A float: a special value, any bit pattern, or a plausible magnitude
    /// (`i16 / 100`, i.e. -327.68..=327.67), chosen by a tag byte.
    pub fn f64(&mut self) -> f64 {
        let tag = self.u8();
        match usize::from(tag) {
            i if i < SPECIAL_F64.len() => SPECIAL_F64[i],
            i if i < 96 => f64::from_bits(u64::from_le_bytes(self.array())),
            _ => f64::from(i16::from_le_bytes(self.array())) / 100.0,
        }
    }

    /// `None` for an even tag byte, else a float.
    pub fn option_f64(&mut self) -> Option<f64> {
        if self.bool() { Some(self.f64()) } else { None }
    }
}
