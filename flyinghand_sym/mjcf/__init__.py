"""The flying hand in MuJoCo: an MJCF model written from the parameters (``model``) and the side-by-side
check of our compiled plant against MuJoCo's engine (``compare``)."""
