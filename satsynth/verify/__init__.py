"""The verification floor: z3 proofs that every reachable box Φ contains the image of its cell
(SPEC §8), and certified tightening of Φ (docs/z3-verification.md).

Imports the synthesis floor and those below; independent of the file formats.
"""
