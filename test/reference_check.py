"""
The reference LP's verdict on a result document's contacts, W rebuilt from the document alone.

Tests confirm every ``ok`` answer this way: positions, inward normals and lambda1 axes as the
document gives them, each contact's ``contact_model`` and ``torsional_friction`` (point contacts
when a document has none), the result's mu, cone edges, centre of mass and length L.
"""

from formclosure_core.closure.lp import reference_closure
from formclosure_core.closure.wrench import model_wrench_matrix
from formclosure_core.problem import ContactModel


def reference_verdict(result, contacts=None):
    """Return whether the reference LP finds ``contacts`` (default: the result's) form-closure."""
    contacts = result['contacts'] if contacts is None else contacts
    models = [ContactModel(c.get('contact_model', 'point'), c.get('torsional_friction', 0.0))
              for c in contacts]
    W = model_wrench_matrix([c['position'] for c in contacts],
                            [c['inward_normal'] for c in contacts],
                            result['friction_coefficient'], result['cone_edges'],
                            result['center_of_mass'], result['characteristic_length'],
                            models, [c['lambda1_axis'] for c in contacts])
    return reference_closure(W).form_closure
