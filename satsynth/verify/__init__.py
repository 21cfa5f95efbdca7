"""The verification floor: z3 proofs that every reachable box Φ contains the image of its cell
(SPEC §3, §8), and certified tightening of Φ (docs/z3-verification.md).

* :mod:`.enclosures` — exact rationals (:func:`binary_fraction`, the binary value of a double),
  dyadic rounding, sin/cos/exp at a rational point, Taylor models with rigorous remainders;
* :mod:`.z3ops` — :class:`Z3Ops`, the z3 interpretation of :mod:`satsynth.model.expr`, and the
  mpmath check of z3's models;
* :mod:`.prove` — one face query (:func:`check_face`) and its :class:`Status`;
* :mod:`.pool` — running tasks inline or in a process pool against a :class:`ProofWorker`;
* :mod:`.sampling` — the (cell, input) pairs to check, their Φ, and sampled values of f;
* :mod:`.reach` — verify-reach: :func:`verify`, the :class:`Report`, the mutation check;
* :mod:`.tighten` — certified bisection of Φ's faces and :func:`tightened_phi`;
* :mod:`.faces` — the z3 decider of the abstraction's grid-line face claims (SPEC §3);
* :mod:`.end_components` — the independent end-component check of a controller on the product
  (SPEC §11): :func:`check_product_controller`, :func:`check_buchi_by_end_components`;
* :mod:`.check_product` — ``satsynth check`` on a product run and ``--method end-components``:
  :func:`check_product` (a :class:`ProductClaim`), :func:`check_buchi_end_components`.

Imports the synthesis floor and those below; independent of the file formats, the plots and
the command line.
"""
from .end_components import (ProductVerdict, check_buchi_by_end_components,
                             check_product_controller)
from .enclosures import TaylorModel, binary_fraction, taylor_model
from .faces import Z3FaceDecider, z3_face_decider
from .pool import ProofWorker
from .prove import QueryResult, Status, check_face
from .reach import Report, check_options, describe, mutate, verify, verify_before_run
from .sampling import phi_for, sample_range, samples_for, select_pairs
from .tighten import TightenedPhi, could_change, tighten_pairs, tightened_phi
from .z3ops import Z3Ops, mp_value, rval

__all__ = ["binary_fraction", "TaylorModel", "taylor_model", "Z3Ops", "rval", "mp_value",
           "check_face", "Status", "QueryResult", "ProofWorker", "select_pairs", "sample_range",
           "phi_for", "samples_for", "verify", "verify_before_run", "check_options", "Report",
           "describe", "mutate", "tighten_pairs", "could_change", "tightened_phi",
           "TightenedPhi", "Z3FaceDecider", "z3_face_decider", "ProductVerdict",
           "check_product_controller", "check_buchi_by_end_components"]
