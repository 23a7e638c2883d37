"""The teaching side of the companion: the book build (``book``), the offline site (``site``), the
chapters' figure helpers (``plotting``), the exercises (``exercise_generation``, the checkers in
``exercises``) and grading (``grading``). Nothing in the numerics imports this subpackage."""
