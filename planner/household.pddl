; tgpo-embodied household domain.
;
; Written for this project from the interface of the TGPO paper's `domain_final`
; (28 predicates + is_receptacle, 24 actions; names, arities and argument order kept so that the
; authors' model outputs and plans stay verifiable). Differences from the published
; file, each covered by a test in tests/planner/test_domain.py:
;   * place_in_receptacle and hand_over_to_person release the object (the published
;     version left `holding` true);
;   * heating works: powering on an `is_heating_device` heats what is on or in it, and
;     placing something on or in a heating device that is on heats it; powering on an
;     `is_heater` heats the heater itself (preheated oven, boiled kettle, lit fireplace);
;   * a static `is_receptacle` (something with a cavity: the scene graph's `in` parents and
;     the catalog types with an interior, see planner/state.py) guards placing inside, so
;     that the planner does not put a book "in" a table lamp or bacon "in" a stove top;
;   * the type `object` of the published file is called `item` here, because
;     unified-planning rejects a type named `object` below the root; `thing` groups
;     everything that is not a room, so that surfaces and receptacles can be furniture,
;     devices or items but never rooms.
;
; Agent model: the agent is "at" a location, which may be a room, a piece of furniture,
; a device, an item or the person (as in the published plans, e.g.
; `(navigate agent_0 kitchen_7 refrigerator_41)`), and navigation between any two
; locations is free; the simulator decides whether a path exists.

(define (domain household)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions
                 :equality :existential-preconditions :universal-preconditions
                 :quantified-preconditions :conditional-effects)

  (:types
    agent location - object
    person physobj - location
    room thing - physobj
    furniture device item - thing
    container - item)

  (:predicates
    (person_at ?p - person ?l - physobj)
    (p_holding ?p - person ?o - physobj)
    (agent_at ?a - agent ?l - location)
    (holding ?a - agent ?o - physobj)
    (handempty ?a - agent)
    (item_on_surface ?x - physobj ?s - physobj)
    (item_in_receptacle ?x - physobj ?r - physobj)
    (furniture_in_room ?f - furniture ?r - room)
    (device_in_room ?d - device ?r - room)
    (next_to ?x - physobj ?y - physobj ?s - physobj)
    (can_only_place_one_object ?s - physobj)
    (can_be_moved ?x - physobj)
    (can_be_opened ?x - physobj)
    (is_open ?x - physobj)
    (is_cleaning_tool ?x - physobj)
    (is_clean ?x - physobj)
    (requires_water_to_clean ?x - physobj)
    (require_floor_cleaner ?x - physobj)
    (is_floor_cleaner ?x - physobj)
    (has_faucet ?x - physobj)
    (is_filled ?x - physobj)
    (can_dispense ?x - physobj)
    (is_powerable ?x - physobj)
    (is_powered_on ?x - physobj)
    (is_heating_device ?x - physobj)
    (is_heater ?x - physobj)
    (is_heated ?x - physobj)
    (is_light_on ?x - physobj)
    (is_receptacle ?x - physobj))

  ; ------------------------------------------------------------------ moving around
  (:action navigate
    :parameters (?a - agent ?from - location ?to - location)
    :precondition (and (agent_at ?a ?from) (not (= ?from ?to)))
    :effect (and (not (agent_at ?a ?from)) (agent_at ?a ?to)))

  ; ------------------------------------------------------------------ pick and place
  ; Picking takes the item off its support and breaks the next_to relations it has there
; (next_to always names the support the two items share, so one quantified variable
; suffices; two would make grounding cubic in the number of objects).
  (:action pick_from_surface
    :parameters (?a - agent ?o - item ?s - thing)
    :precondition (and (agent_at ?a ?o) (handempty ?a) (item_on_surface ?o ?s))
    :effect (and (holding ?a ?o) (not (handempty ?a)) (not (item_on_surface ?o ?s))
                 (forall (?y - physobj)
                   (and (when (next_to ?o ?y ?s) (not (next_to ?o ?y ?s)))
                        (when (next_to ?y ?o ?s) (not (next_to ?y ?o ?s)))))))

  (:action pick_from_receptacle
    :parameters (?a - agent ?o - item ?r - thing)
    :precondition (and (agent_at ?a ?o) (handempty ?a) (item_in_receptacle ?o ?r)
                       (or (not (can_be_opened ?r)) (is_open ?r)))
    :effect (and (holding ?a ?o) (not (handempty ?a)) (not (item_in_receptacle ?o ?r))
                 (forall (?y - physobj)
                   (and (when (next_to ?o ?y ?r) (not (next_to ?o ?y ?r)))
                        (when (next_to ?y ?o ?r) (not (next_to ?y ?o ?r)))))))

  ; A surface marked can_only_place_one_object takes an item only while it is empty.
  (:action place_on_surface
    :parameters (?a - agent ?o - item ?s - thing)
    :precondition (and (agent_at ?a ?s) (holding ?a ?o) (not (= ?o ?s))
                       (or (not (can_only_place_one_object ?s))
                           (not (exists (?x - physobj) (item_on_surface ?x ?s)))))
    :effect (and (not (holding ?a ?o)) (handempty ?a) (item_on_surface ?o ?s)
                 (when (and (is_heating_device ?s) (is_powered_on ?s)) (is_heated ?o))))

  (:action place_in_receptacle
    :parameters (?a - agent ?o - item ?r - thing)
    :precondition (and (agent_at ?a ?r) (holding ?a ?o) (not (= ?o ?r)) (is_receptacle ?r)
                       (or (not (can_be_opened ?r)) (is_open ?r)))
    :effect (and (not (holding ?a ?o)) (handempty ?a) (item_in_receptacle ?o ?r)
                 (when (and (is_heating_device ?r) (is_powered_on ?r)) (is_heated ?o))))

  (:action place_next_to_surface
    :parameters (?a - agent ?o - item ?ref - thing ?s - thing)
    :precondition (and (agent_at ?a ?s) (holding ?a ?o) (item_on_surface ?ref ?s)
                       (not (= ?o ?ref)) (not (= ?o ?s)) (not (can_only_place_one_object ?s)))
    :effect (and (not (holding ?a ?o)) (handempty ?a) (item_on_surface ?o ?s)
                 (next_to ?o ?ref ?s)
                 (when (and (is_heating_device ?s) (is_powered_on ?s)) (is_heated ?o))))

  (:action place_next_to_inside
    :parameters (?a - agent ?o - item ?ref - thing ?r - thing)
    :precondition (and (agent_at ?a ?r) (holding ?a ?o) (item_in_receptacle ?ref ?r)
                       (not (= ?o ?ref)) (not (= ?o ?r)) (is_receptacle ?r)
                       (or (not (can_be_opened ?r)) (is_open ?r)))
    :effect (and (not (holding ?a ?o)) (handempty ?a) (item_in_receptacle ?o ?r)
                 (next_to ?o ?ref ?r)
                 (when (and (is_heating_device ?r) (is_powered_on ?r)) (is_heated ?o))))

  ; ------------------------------------------------------------------ articulated things
  ; Opening and closing need a free hand.
  (:action open
    :parameters (?a - agent ?x - thing)
    :precondition (and (agent_at ?a ?x) (handempty ?a) (can_be_opened ?x) (not (is_open ?x)))
    :effect (is_open ?x))

  (:action close
    :parameters (?a - agent ?x - thing)
    :precondition (and (agent_at ?a ?x) (handempty ?a) (can_be_opened ?x) (is_open ?x))
    :effect (not (is_open ?x)))

  ; ------------------------------------------------------------------ power, heat, light
  (:action power_on
    :parameters (?a - agent ?x - thing)
    :precondition (and (agent_at ?a ?x) (is_powerable ?x) (not (is_powered_on ?x)))
    :effect (and (is_powered_on ?x)
                 (when (is_heater ?x) (is_heated ?x))
                 (forall (?o - item)
                   (when (and (is_heating_device ?x)
                              (or (item_on_surface ?o ?x) (item_in_receptacle ?o ?x)))
                     (is_heated ?o)))))

  (:action power_off
    :parameters (?a - agent ?x - thing)
    :precondition (and (agent_at ?a ?x) (is_powerable ?x) (is_powered_on ?x))
    :effect (and (not (is_powered_on ?x)) (not (is_light_on ?x))))

  ; Lamps (powerable: only while switched on, so power_off can put them out again) and
  ; candles or fireplaces (heating devices without power) can be lit.
  (:action light_on
    :parameters (?a - agent ?x - thing)
    :precondition (and (agent_at ?a ?x) (not (is_light_on ?x))
                       (or (and (is_powerable ?x) (is_powered_on ?x))
                           (and (not (is_powerable ?x)) (is_heating_device ?x))))
    :effect (is_light_on ?x))

  ; ------------------------------------------------------------------ liquids
  (:action fill_from_faucet
    :parameters (?a - agent ?c - container ?f - thing)
    :precondition (and (agent_at ?a ?f) (holding ?a ?c) (has_faucet ?f) (not (is_filled ?c)))
    :effect (is_filled ?c))

  ; A powerable dispenser (coffee machine, water dispenser) must be on.
  (:action dispense_from_device
    :parameters (?a - agent ?d - thing ?c - container)
    :precondition (and (agent_at ?a ?d) (holding ?a ?c) (can_dispense ?d) (not (= ?d ?c))
                       (not (is_filled ?c))
                       (or (not (is_powerable ?d)) (is_powered_on ?d)))
    :effect (is_filled ?c))

  (:action pour_into
    :parameters (?a - agent ?c - container ?t - thing)
    :precondition (and (agent_at ?a ?t) (holding ?a ?c) (is_filled ?c) (not (= ?c ?t)))
    :effect (and (not (is_filled ?c)) (is_filled ?t)))

  ; An appliance with a water tank is filled from a full container that the agent holds.
  (:action fill_device_with_water
    :parameters (?a - agent ?d - thing)
    :precondition (and (agent_at ?a ?d) (is_powerable ?d) (not (is_filled ?d))
                       (exists (?c - container) (and (holding ?a ?c) (is_filled ?c))))
    :effect (and (is_filled ?d)
                 (forall (?c - container) (when (holding ?a ?c) (not (is_filled ?c))))))

  ; Empty a container into a sink (anything with a faucet).
  (:action pour
    :parameters (?a - agent ?c - container ?s - thing)
    :precondition (and (agent_at ?a ?s) (holding ?a ?c) (is_filled ?c) (has_faucet ?s))
    :effect (not (is_filled ?c)))

  ; ------------------------------------------------------------------ cleaning
  (:action clean_item_with_faucet
    :parameters (?a - agent ?o - item ?f - thing)
    :precondition (and (agent_at ?a ?f) (holding ?a ?o) (has_faucet ?f) (not (is_clean ?o)))
    :effect (is_clean ?o))

  ; Items that need water can only be cleaned at a faucet.
  (:action clean_item
    :parameters (?a - agent ?tool - item ?t - item)
    :precondition (and (agent_at ?a ?t) (holding ?a ?tool) (is_cleaning_tool ?tool)
                       (not (= ?tool ?t)) (not (is_clean ?t)) (not (requires_water_to_clean ?t)))
    :effect (is_clean ?t))

  (:action clean_furniture
    :parameters (?a - agent ?tool - item ?f - thing)
    :precondition (and (agent_at ?a ?f) (holding ?a ?tool) (is_cleaning_tool ?tool)
                       (not (= ?tool ?f)) (not (is_clean ?f)))
    :effect (is_clean ?f))

  ; A room whose floor requires a floor cleaner needs a tool that is one.
  (:action clean_room_floor
    :parameters (?a - agent ?tool - item ?r - room)
    :precondition (and (agent_at ?a ?r) (holding ?a ?tool) (is_cleaning_tool ?tool)
                       (not (is_clean ?r))
                       (or (not (require_floor_cleaner ?r)) (is_floor_cleaner ?tool)))
    :effect (is_clean ?r))

  ; ------------------------------------------------------------------ rearranging the house
  (:action move_furniture_to_room
    :parameters (?a - agent ?f - furniture ?from - room ?to - room)
    :precondition (and (agent_at ?a ?f) (handempty ?a) (can_be_moved ?f)
                       (furniture_in_room ?f ?from) (not (= ?from ?to)))
    :effect (and (not (furniture_in_room ?f ?from)) (furniture_in_room ?f ?to)))

  (:action move_device_to_room
    :parameters (?a - agent ?d - device ?from - room ?to - room)
    :precondition (and (agent_at ?a ?d) (handempty ?a) (can_be_moved ?d)
                       (device_in_room ?d ?from) (not (= ?from ?to)))
    :effect (and (not (device_in_room ?d ?from)) (device_in_room ?d ?to)))

  ; ------------------------------------------------------------------ the person
  (:action hand_over_to_person
    :parameters (?a - agent ?p - person ?o - item)
    :precondition (and (agent_at ?a ?p) (holding ?a ?o))
    :effect (and (not (holding ?a ?o)) (handempty ?a) (p_holding ?p ?o)))
)
