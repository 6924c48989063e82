//! Actuator names S1–S3 (straight) and T1–T3 (bell crank), the order of every 6-array.

use core::fmt;

/// One of the six actuators. The discriminant is its index in every 6-array.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Actuator {
    /// Straight actuator 1.
    S1 = 0,
    /// Straight actuator 2.
    S2 = 1,
    /// Straight actuator 3.
    S3 = 2,
    /// Bell-crank actuator 1.
    T1 = 3,
    /// Bell-crank actuator 2.
    T2 = 4,
    /// Bell-crank actuator 3.
    T3 = 5,
}

/// All six actuators in array order.
pub const ACTUATORS: [Actuator; 6] = [
    Actuator::S1,
    Actuator::S2,
    Actuator::S3,
    Actuator::T1,
    Actuator::T2,
    Actuator::T3,
];

impl Actuator {
    /// All six, in array order (the same as [`ACTUATORS`]).
    pub const ALL: [Actuator; 6] = ACTUATORS;

    /// Their names, in array order.
    pub const NAMES: [&'static str; 6] = ["S1", "S2", "S3", "T1", "T2", "T3"];

    /// Index 0–5 in every per-actuator array.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The actuator at `index`, or `None` past 5.
    pub const fn from_index(index: usize) -> Option<Self> {
        match index {
            0 => Some(Self::S1),
            1 => Some(Self::S2),
            2 => Some(Self::S3),
            3 => Some(Self::T1),
            4 => Some(Self::T2),
            5 => Some(Self::T3),
            _ => None,
        }
    }

    /// Straight actuator `i` (0–2); indices past 2 saturate at S3.
    pub const fn straight(i: usize) -> Self {
        match i {
            0 => Self::S1,
            1 => Self::S2,
            _ => Self::S3,
        }
    }

    /// Bell-crank actuator `i` (0–2); indices past 2 saturate at T3.
    pub const fn bell_crank(i: usize) -> Self {
        match i {
            0 => Self::T1,
            1 => Self::T2,
            _ => Self::T3,
        }
    }

    /// The name used in every message: `"S1"` … `"T3"`.
    pub const fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// Parses `"S1"` … `"T3"`.
    pub fn from_name(name: &str) -> Option<Self> {
        ACTUATORS.iter().copied().find(|a| a.name() == name)
    }

    /// True for T1–T3.
    pub const fn is_bell_crank(self) -> bool {
        self.index() >= 3
    }
}

impl fmt::Display for Actuator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One value per actuator, indexed by [`Actuator`] (and, as the plain array it derefs to, by
/// position 0–5 in the order S1, S2, S3, T1, T2, T3).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PerActuator<T>(pub [T; 6]);

impl<T> PerActuator<T> {
    /// The value of each actuator from `f(actuator)`.
    pub fn from_fn(mut f: impl FnMut(Actuator) -> T) -> Self {
        Self(core::array::from_fn(|i| f(ACTUATORS[i % 6])))
    }

    /// The value of `a`. Never panics (the discriminant is 0–5 by construction); the same
    /// as `self[a]`, spelled as a method where a lint forbids indexing.
    pub fn at(&self, a: Actuator) -> &T {
        &self[a]
    }

    /// The value of `a`, mutable. Never panics.
    pub fn at_mut(&mut self, a: Actuator) -> &mut T {
        &mut self[a]
    }

    /// Each actuator with its value, in order (the array's own `iter` gives the values).
    pub fn by_actuator(&self) -> impl Iterator<Item = (Actuator, &T)> {
        ACTUATORS.into_iter().zip(self.0.iter())
    }
}

impl<T> core::ops::Index<Actuator> for PerActuator<T> {
    type Output = T;
    fn index(&self, a: Actuator) -> &T {
        // The discriminant is 0–5 by construction: the index is always in bounds.
        &self.0[a.index()]
    }
}

impl<T> core::ops::IndexMut<Actuator> for PerActuator<T> {
    fn index_mut(&mut self, a: Actuator) -> &mut T {
        &mut self.0[a.index()]
    }
}

/// By position 0–5, for numeric code that walks a per-actuator array beside a 6-vector;
/// past 5 it panics as an array does (code that must not panic indexes by [`Actuator`]).
impl<T> core::ops::Index<usize> for PerActuator<T> {
    type Output = T;
    fn index(&self, i: usize) -> &T {
        &self.0[i]
    }
}

impl<T> core::ops::IndexMut<usize> for PerActuator<T> {
    fn index_mut(&mut self, i: usize) -> &mut T {
        &mut self.0[i]
    }
}

impl<T> core::ops::Deref for PerActuator<T> {
    type Target = [T; 6];
    fn deref(&self) -> &[T; 6] {
        &self.0
    }
}

impl<T> core::ops::DerefMut for PerActuator<T> {
    fn deref_mut(&mut self) -> &mut [T; 6] {
        &mut self.0
    }
}

impl<T> IntoIterator for PerActuator<T> {
    type Item = T;
    type IntoIter = core::array::IntoIter<T, 6>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.into_iter()
    }
}

impl<'a, T> IntoIterator for &'a PerActuator<T> {
    type Item = &'a T;
    type IntoIter = core::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl<'a, T> IntoIterator for &'a mut PerActuator<T> {
    type Item = &'a mut T;
    type IntoIter = core::slice::IterMut<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter_mut()
    }
}

impl<T> From<[T; 6]> for PerActuator<T> {
    fn from(a: [T; 6]) -> Self {
        Self(a)
    }
}
