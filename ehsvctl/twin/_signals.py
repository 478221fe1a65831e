"""Names, units and meanings of the EHA signals the exports carry (SI)."""

#: inputs (com, load, psr): unit, meaning
INPUTS = {
    "com": ("m", "position command"),
    "load": ("N", "external load F_R (positive opposes +x)"),
    "psr": ("Pa", "supply-return pressure P_SR (> 0)"),
}
#: exported outputs, in order: unit, meaning
OUTPUTS = {
    "x": ("m", "jack position x_J"),
    "v": ("m/s", "jack velocity"),
    "xs": ("m", "spool displacement x_S"),
    "p12": ("Pa", "differential pressure P12 = P1 - P2"),
    "q": ("m^3/s", "jack flow Q_J"),
    "i": ("A", "servo current (amplifier output)"),
}
#: physical units of the model's states
STATE_UNITS = dict(
    i_f="A", xs="m", vs="m/s", x="m", v="m/s", x_load="m", p12="Pa", p1="Pa", p2="Pa"
)
