"""Control laws of a researcher's own, written against twoarm_mj.laws.Law, with configs that run them."""
