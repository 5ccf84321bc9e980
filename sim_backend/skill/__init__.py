"""The humanoids' skill runtime: the skill table, bundles, stroke references, tracking, reach, ball control,
the mixer's blend and the controller that plays them."""
