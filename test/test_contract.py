"""The rclpy bindings of the topic contract (``topics``) say what its data (``contract``) says."""

from mr_adaptive_control import contract
from mr_adaptive_control import topics as T
from mr_adaptive_control.bag.writer import qos_to_dict


def test_every_contract_entry_is_bound_with_its_qos():
    """Same entries in the same order; each QoSProfile is the one its data describes."""
    assert [t.name for t in T.CONTRACT] == [t.name for t in contract.CONTRACT]
    for bound, data in zip(T.CONTRACT, contract.CONTRACT):
        assert (bound.type, bound.publisher, bound.content) == (data.type, data.publisher,
                                                                data.content)
        assert qos_to_dict(bound.qos) == qos_to_dict(data.qos), bound.name
        assert T.message_class(bound).__name__ == data.type.rsplit('/', 1)[1]
    assert [t.name for t in T.MEASUREMENT_TOPICS] == [
        t.name for t in contract.MEASUREMENT_TOPICS]


def test_best_effort_changes_only_the_data_topics():
    """sample_qos: the data topics become best effort, the state and tool topics do not."""
    best_effort = qos_to_dict(T.sample_qos(T.STRUCTURE_STATE, 'best_effort'))
    assert best_effort == qos_to_dict(contract.SAMPLE_QOS_BEST_EFFORT)
    assert T.sample_qos(T.PLANT_RUNNING, 'best_effort') is T.RUN_QOS
    assert qos_to_dict(T.RUN_QOS)['durability'] == 'transient_local'
