//! The controller's general-purpose registers and what each RTDE field name reads or writes.

use flowrt_runtime::rtde::{Value, output_type};

/// UR's register file: 48 int and 48 double registers each way, 128 bit registers each way.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Registers {
    pub input_int: [i32; 48],
    pub input_double: [f64; 48],
    pub input_bits: u128,
    pub output_int: [i32; 48],
    pub output_double: [f64; 48],
    pub output_bits: u128,
}

impl Default for Registers {
    fn default() -> Self {
        Registers {
            input_int: [0; 48],
            input_double: [0.0; 48],
            input_bits: 0,
            output_int: [0; 48],
            output_double: [0.0; 48],
            output_bits: 0,
        }
    }
}

/// One register, as an RTDE name addresses it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Register {
    Int(usize),
    Double(usize),
    /// A single bit register, 64..=127.
    Bit(u32),
    /// Bits 0..=31 (`0`) or 32..=63 (`1`) as one UINT32.
    BitWord(u32),
}

/// A register name split into its direction (`true` = input) and register.
pub fn parse_register(name: &str) -> Option<(bool, Register)> {
    let (input, rest) = if let Some(r) = name.strip_prefix("input_") {
        (true, r)
    } else {
        (false, name.strip_prefix("output_")?)
    };
    let reg = match rest {
        "bit_registers0_to_31" => Register::BitWord(0),
        "bit_registers32_to_63" => Register::BitWord(1),
        _ => {
            // The table already checked the index ranges; only names it accepts get here.
            output_type(name)?;
            let index = |p: &str| rest.strip_prefix(p).and_then(|n| n.parse::<u32>().ok());
            if let Some(i) = index("int_register_") {
                Register::Int(i as usize)
            } else if let Some(i) = index("double_register_") {
                Register::Double(i as usize)
            } else {
                Register::Bit(index("bit_register_")?)
            }
        }
    };
    Some((input, reg))
}

impl Registers {
    pub fn read(&self, input: bool, reg: Register) -> Value {
        let (ints, doubles, bits) = if input {
            (&self.input_int, &self.input_double, self.input_bits)
        } else {
            (&self.output_int, &self.output_double, self.output_bits)
        };
        match reg {
            Register::Int(i) => Value::Int32(ints[i]),
            Register::Double(i) => Value::Double(doubles[i]),
            Register::Bit(b) => Value::Bool(bits >> b & 1 == 1),
            Register::BitWord(w) => Value::Uint32((bits >> (32 * w)) as u32),
        }
    }

    /// Writes an input register; a value of the wrong type is ignored (recipes are type-checked).
    pub fn write_input(&mut self, reg: Register, v: Value) {
        match (reg, v) {
            (Register::Int(i), Value::Int32(x)) => self.input_int[i] = x,
            (Register::Double(i), Value::Double(x)) => self.input_double[i] = x,
            (Register::Bit(b), Value::Bool(x)) => {
                self.input_bits = (self.input_bits & !(1 << b)) | ((x as u128) << b);
            }
            (Register::BitWord(w), Value::Uint32(x)) => {
                let shift = 32 * w;
                self.input_bits =
                    (self.input_bits & !(0xffff_ffffu128 << shift)) | ((x as u128) << shift);
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_to_registers() {
        assert_eq!(
            parse_register("input_int_register_24"),
            Some((true, Register::Int(24)))
        );
        assert_eq!(
            parse_register("output_double_register_47"),
            Some((false, Register::Double(47)))
        );
        assert_eq!(
            parse_register("input_bit_register_64"),
            Some((true, Register::Bit(64)))
        );
        assert_eq!(
            parse_register("output_bit_registers32_to_63"),
            Some((false, Register::BitWord(1)))
        );
        assert_eq!(parse_register("input_int_register_48"), None);
        assert_eq!(parse_register("actual_q"), None);
    }

    #[test]
    fn bit_words_and_bits_share_storage() {
        let mut r = Registers::default();
        r.write_input(Register::BitWord(1), Value::Uint32(0x8000_0001));
        assert_eq!(r.read(true, Register::BitWord(0)), Value::Uint32(0));
        assert_eq!(r.input_bits, (0x8000_0001u128) << 32);
        r.write_input(Register::Bit(100), Value::Bool(true));
        assert_eq!(r.read(true, Register::Bit(100)), Value::Bool(true));
        r.write_input(Register::Bit(100), Value::Bool(false));
        assert_eq!(r.read(true, Register::Bit(100)), Value::Bool(false));
    }
}
