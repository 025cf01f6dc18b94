"""A frozen copy of the control laws as they were before the float rewrite (main at f287e29:
``flightstack/control/{controller,attitude,position,integral,allocator,arm_terms,arm,small}.py``,
only the imports changed). The equivalence tests (``test_equivalence.py``) run it side by side
with the package's laws; do not edit it to make a test pass.
"""
